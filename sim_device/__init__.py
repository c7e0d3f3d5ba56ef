"""The emulated vehicle: firmware emulator, numpy plant ("truth" physics), wind, mocap emulator."""
