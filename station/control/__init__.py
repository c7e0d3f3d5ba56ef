"""Controllers: the MPC, the cascade PID and the open loop, in the shared lifecycle."""
