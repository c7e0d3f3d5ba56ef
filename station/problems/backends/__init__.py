"""Solver back ends for the MHE and the MPC: fast real-time iteration, do-mpc reference."""
