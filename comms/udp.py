"""UDP transport: one bound socket, a fixed peer or "reply to the last valid sender".

See `comms.uri` for the URI and `comms.link` for the threads. The receive thread blocks in a
plain ``recvfrom`` (no poll before each read: lowest latency); `close` wakes it with ``shutdown``
and, as a second wake-up, an empty datagram addressed to the socket itself, then joins it with a
deadline.
"""

from __future__ import annotations

import contextlib
import socket
from typing import Any

from comms.errors import LinkOpenError, LinkSendError, NoPeerError
from comms.link import Link
from comms.uri import UdpSpec
from firmware_protocol.codec import MAX_FRAME_BYTES, Codec

RECV_BUFFER_BYTES = 65535
JOIN_TIMEOUT_S = 1.0


def _resolve(spec: UdpSpec, host: str, port: int, what: str) -> tuple[int, tuple]:
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
    except socket.gaierror as exc:
        raise LinkOpenError(f"link {spec.uri!r}: cannot resolve {what} {host!r}: {exc}") from exc
    family, _, _, _, address = infos[0]
    return family, address


class UdpLink(Link):
    """A `Link` over one UDP socket (see the module docstring)."""

    def __init__(self, spec: UdpSpec, **options: Any) -> None:
        super().__init__(spec.uri, **options)
        family, bind_address = _resolve(spec, spec.host, spec.port, "bind address")
        self._peer: tuple | None = None
        if spec.peer is not None:
            peer_family, self._peer = _resolve(spec, *spec.peer, "peer")
            if peer_family != family:
                raise LinkOpenError(
                    f"link {spec.uri!r}: bind address and peer are different address families"
                )
        self._sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            self._sock.bind(bind_address)
        except OSError as exc:
            self._sock.close()
            raise LinkOpenError(f"link {spec.uri!r}: cannot bind {bind_address}: {exc}") from exc
        self._fixed_peer = spec.peer is not None
        # With a Codec no valid frame is longer than MAX_FRAME_BYTES: reading one byte more is
        # enough to refuse longer datagrams (TOO_LONG) and spares a 64 KiB buffer per datagram.
        self._recv_bytes = (
            MAX_FRAME_BYTES + 1 if isinstance(options.get("codec"), Codec) else RECV_BUFFER_BYTES
        )
        self._start()

    @property
    def local_address(self) -> tuple:
        """The bound (host, port), useful after binding port 0."""
        return self._sock.getsockname()

    @property
    def peer(self) -> tuple | None:
        """Where `send` goes: the fixed peer, or the last valid sender (None before any)."""
        return self._peer

    def _send(self, data: bytes) -> None:
        peer = self._peer
        if peer is None:
            raise NoPeerError(
                f"link {self.uri!r}: no peer yet (no peer= in the URI and nothing valid received)"
            )
        try:
            self._sock.sendto(data, peer)
        except OSError as exc:
            raise LinkSendError(
                f"link {self.uri!r}: sending {len(data)} bytes failed: {exc}"
            ) from exc

    def _receive_loop(self) -> None:
        recvfrom, deliver, closed = self._sock.recvfrom, self._deliver, self._closed.is_set
        size = self._recv_bytes
        while True:
            try:
                data, sender = recvfrom(size)
            except OSError as exc:
                if not closed():
                    self.receive_error = exc  # visible to the caller; the link receives no more
                return
            if closed():
                return
            # An ICMP error or shutdown() wake-up yields an empty read with no sender.
            if sender is not None:
                deliver(data, sender)

    def _accepted(self, sender: Any) -> None:
        if not self._fixed_peer:
            self._peer = sender  # reply to the last valid sender

    def _shutdown(self) -> None:
        # Unconnected UDP sockets report ENOTCONN but a blocked recvfrom still wakes on Linux.
        with contextlib.suppress(OSError):
            self._sock.shutdown(socket.SHUT_RDWR)
        self._wake_receiver()
        if self._thread is not None:
            self._thread.join(JOIN_TIMEOUT_S)
        self._sock.close()

    def _wake_receiver(self) -> None:
        host, port = self._sock.getsockname()[:2]
        if host in ("0.0.0.0", "::"):
            host = "127.0.0.1" if self._sock.family == socket.AF_INET else "::1"
        with (
            contextlib.suppress(OSError),
            socket.socket(self._sock.family, socket.SOCK_DGRAM) as waker,
        ):
            waker.sendto(b"", (host, port))
