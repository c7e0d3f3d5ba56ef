"""The mocap source a URI names: `natnet://` is OptiTrack Motive, any link URI the datagram."""

from __future__ import annotations

from station.mocap.base import MocapSource
from station.mocap.datagram import MocapStream
from station.mocap.natnet_source import SCHEME as NATNET_SCHEME
from station.mocap.natnet_source import NatNetStream


def open_mocap(uri: str, queue_size: int = 1024) -> MocapSource:
    """The source `uri` names: natnet://... (Motive, station/mocap/natnet_source.py) or a comms
    link URI carrying the mocap datagram (udp://..., zenoh://...; station/mocap/datagram.py)."""
    if uri.startswith(f"{NATNET_SCHEME}://"):
        return NatNetStream(uri, queue_size=queue_size)
    return MocapStream(uri, queue_size=queue_size)
