"""The simulation shells (composition root: may import sim_device): the lockstep runner
and the emulated vehicle as a child process."""
