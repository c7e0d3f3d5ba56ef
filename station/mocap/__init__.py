"""Motion-capture sources behind one sample type: the frame adapter, the emulator datagram
stream and OptiTrack NatNet."""
