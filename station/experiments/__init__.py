"""Offline experiments on the simulation shells: model validation against recorded
flights, MPC and PID tuning."""
