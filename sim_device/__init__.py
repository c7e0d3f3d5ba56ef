"""The emulated vehicle: firmware emulator, the numpy plant ("truth" physics), wind field and mocap emulator."""
