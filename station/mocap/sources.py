"""The mocap source a URI names: `natnet://` is OptiTrack Motive, `mocap://` the motioncapture
library (Vicon, OptiTrack, Qualisys, VRPN, mock), `replay://` a recorded flight, any link URI the
datagram."""

from __future__ import annotations

from station.mocap.base import MocapSource
from station.mocap.datagram import MocapStream
from station.mocap.library import SCHEME as LIBRARY_SCHEME
from station.mocap.library import LibraryStream
from station.mocap.natnet_source import SCHEME as NATNET_SCHEME
from station.mocap.natnet_source import NatNetStream
from station.mocap.replay import SCHEME as REPLAY_SCHEME
from station.mocap.replay import ReplayStream


def open_mocap(uri: str, queue_size: int = 1024) -> MocapSource:
    """The source `uri` names: natnet://... (Motive, station/mocap/natnet_source.py), mocap://...
    (the motioncapture library, station/mocap/library.py), replay://FILE (a recorded flight,
    station/mocap/replay.py) or a comms link URI carrying the mocap datagram (udp://...,
    zenoh://...; station/mocap/datagram.py)."""
    if uri.startswith(f"{NATNET_SCHEME}://"):
        return NatNetStream(uri, queue_size=queue_size)
    if uri.startswith(f"{LIBRARY_SCHEME}://"):
        return LibraryStream(uri, queue_size=queue_size)
    if uri.startswith(f"{REPLAY_SCHEME}://"):
        return ReplayStream(uri)
    return MocapStream(uri, queue_size=queue_size)


def is_replay(uri: str) -> bool:
    """Whether `uri` names a recorded flight (a station on it runs estimate-only)."""
    return uri.startswith(f"{REPLAY_SCHEME}://")
