"""Links between the station and the vehicle: one Link interface, UDP and Zenoh behind URIs.

    from comms import open_link
    with open_link("udp://0.0.0.0:0?peer=127.0.0.1:47000", codec=codec) as link:
        link.send(codec.encode(message, timestamp_us=now_us))
        frame = link.recv(timeout=0.1)        # a Frame, or None after the timeout

URIs are documented in `comms.uri`; the interface and its threads in `comms.link`; statistics in
`comms.stats`.
"""

from __future__ import annotations

from typing import Any

from comms.errors import (
    LinkClosedError,
    LinkError,
    LinkOpenError,
    LinkSendError,
    LinkUriError,
    NoPeerError,
)
from comms.link import Link
from comms.stats import LinkStats, LinkStatsSnapshot
from comms.uri import UdpSpec, ZenohSpec, parse_uri

__all__ = [
    "Link",
    "LinkClosedError",
    "LinkError",
    "LinkOpenError",
    "LinkSendError",
    "LinkStats",
    "LinkStatsSnapshot",
    "LinkUriError",
    "NoPeerError",
    "open_link",
    "parse_uri",
]


def open_link(
    uri: str,
    *,
    codec: Any | None = None,
    recv_mode: str = "queue",
    queue_size: int = 64,
    stats: LinkStats | None = None,
    receiver: str = "thread",
) -> Link:
    """Open the link `uri` names and start its receive thread (unless read by the caller).

    codec: a `firmware_protocol.codec.Codec`; when given, `recv` returns decoded Frames and
        rejected datagrams are counted by reason in `link.stats`; otherwise `recv` returns bytes.
    recv_mode: ``"queue"`` (bounded FIFO of `queue_size`, oldest dropped when full) or
        ``"latest"`` (only the newest item is kept).
    receiver: ``"thread"`` (a receive thread reads the transport) or ``"caller"`` (UDP only:
        `recv` reads the socket in the calling thread, no hand-over between threads); a
        ``receiver=`` in a UDP URI overrides it. See `comms.link`, "Threads".
    Raises `LinkUriError` for a malformed URI and `LinkOpenError` when the link cannot be set up.
    """
    spec = parse_uri(uri)
    options = {"codec": codec, "recv_mode": recv_mode, "queue_size": queue_size, "stats": stats}
    if isinstance(spec, UdpSpec):
        from comms.udp import UdpLink

        return UdpLink(spec, **options, receiver=spec.receiver or receiver)
    if not isinstance(spec, ZenohSpec):
        raise LinkUriError(f"link URI {uri!r}: no link implements {type(spec).__name__}")
    # Imported on demand: loading the Zenoh runtime costs time that UDP-only users need not pay.
    from comms.zenoh_link import ZenohLink

    return ZenohLink(spec, **options, receiver=receiver)
