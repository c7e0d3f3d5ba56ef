"""Motion-capture sources behind one interface (`MocapSource`): the frame adapter, the
emulator's datagram stream and OptiTrack NatNet, chosen by URI (`open_mocap`)."""

from __future__ import annotations

from station.mocap.adapter import MocapInput, MocapSample, pose_ned_from_zup
from station.mocap.base import MocapSource, PollingSource
from station.mocap.sources import open_mocap

__all__ = [
    "MocapInput",
    "MocapSample",
    "MocapSource",
    "PollingSource",
    "open_mocap",
    "pose_ned_from_zup",
]
