"""UDP transport: one bound socket, a fixed peer or "reply to the last valid sender".

See `comms.uri` for the URI and `comms.link` for the threads. The receive thread blocks in a
plain ``recvfrom`` (no poll before each read: lowest latency); `close` wakes it with ``shutdown``
and, as a second wake-up, an empty datagram addressed to the socket itself, then joins it with a
deadline.

With ``receiver="caller"`` there is no receive thread: `recv` blocks in one ``recvmsg`` per
datagram in the caller's thread, its timeout given to the kernel (``SO_RCVTIMEO``, set only when
it changes; a poll is a ``MSG_DONTWAIT`` read), so a frame costs the same system calls as a raw
socket's. On Linux ``SO_RXQ_OVFL`` makes each datagram carry the socket's count of datagrams the
kernel dropped for a full buffer, which is added to ``stats.dropped``. `close` wakes a blocked
`recv` the same two ways and waits (with a deadline) for it to leave the socket before closing it,
so the descriptor is never closed under a reader.
"""

from __future__ import annotations

import contextlib
import math
import select
import socket
import struct
import sys
import threading
import time
from typing import Any

from comms.errors import LinkOpenError, LinkSendError, NoPeerError
from comms.link import REJECTED, Link
from comms.uri import UdpSpec
from firmware_protocol.codec import MAX_FRAME_BYTES, Codec

RECV_BUFFER_BYTES = 65535
JOIN_TIMEOUT_S = 1.0
# SO_RXQ_OVFL (Linux; not every Python names it): datagrams carry the socket's drop count.
_SO_RXQ_OVFL = getattr(socket, "SO_RXQ_OVFL", 40 if sys.platform.startswith("linux") else None)
_DROP_COUNT = struct.Struct("=I")
_TIMEVAL = struct.Struct("@ll")
_DONTWAIT = socket.MSG_DONTWAIT


def _resolve(spec: UdpSpec, host: str, port: int, what: str) -> tuple[int, tuple]:
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
    except socket.gaierror as exc:
        raise LinkOpenError(f"link {spec.uri!r}: cannot resolve {what} {host!r}: {exc}") from exc
    family, _, _, _, address = infos[0]
    return family, address


class UdpLink(Link):
    """A `Link` over one UDP socket (see the module docstring)."""

    CALLER_RECEIVER = True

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
        self._reply_to_sender = spec.peer is None
        # With a Codec no valid frame is longer than MAX_FRAME_BYTES: reading one byte more is
        # enough to refuse longer datagrams (TOO_LONG) and spares a 64 KiB buffer per datagram.
        self._recv_bytes = (
            MAX_FRAME_BYTES + 1 if isinstance(options.get("codec"), Codec) else RECV_BUFFER_BYTES
        )
        self._rx_lock = threading.Lock()  # receiver="caller": held by the `recv` reading
        self._rcvtimeo_us: int | None = None  # SO_RCVTIMEO as last set (None: never, blocks)
        self._cmsg_bytes = 0
        self._kernel_drops = 0
        if self.receiver == "caller" and _SO_RXQ_OVFL is not None:
            with contextlib.suppress(OSError):
                self._sock.setsockopt(socket.SOL_SOCKET, _SO_RXQ_OVFL, 1)
                self._cmsg_bytes = socket.CMSG_SPACE(_DROP_COUNT.size)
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

    def pending(self) -> int:
        """Items waiting; with ``receiver="caller"`` 1 when a datagram (not yet decoded, so
        perhaps one that will be refused) waits in the socket, else 0."""
        if self.receiver == "thread":
            return super().pending()
        if self.closed:
            return 0
        with contextlib.suppress(OSError, ValueError):
            return int(bool(select.select([self._sock], [], [], 0)[0]))
        return 0

    # -- receiver="caller" -------------------------------------------------------------------
    def _recv_here(self, timeout: float | None) -> Any | None:
        if self._is_closed:
            return None
        if timeout is None:
            deadline = None
            self._rx_lock.acquire()
        else:
            deadline = time.monotonic() + timeout
            if not self._rx_lock.acquire(timeout=max(timeout, 0.0)):
                return None  # another thread was reading all that time
        try:
            item = self._next_valid(deadline)
            if item is not REJECTED and self.recv_mode == "latest":
                while (newer := self._next_valid(0.0)) is not REJECTED:
                    self.stats.note_dropped()
                    item = newer
            return None if item is REJECTED else item
        finally:
            self._rx_lock.release()

    def _next_valid(self, deadline: float | None) -> Any:
        """The next accepted item read before `deadline` (monotonic s; None: no limit; 0.0:
        only what is already waiting), or REJECTED when there is none (timeout, closed).

        Everything up to the blocking read is done before it; after it only what a frame
        needs (it is on the latency path)."""
        sock, size, cmsg_bytes = self._sock, self._recv_bytes, self._cmsg_bytes
        while not self._is_closed:
            try:
                if deadline is not None and (wait_s := deadline - time.monotonic()) <= 0:
                    data, ancillary, _, sender = sock.recvmsg(size, cmsg_bytes, _DONTWAIT)
                else:
                    # The kernel's SO_RCVTIMEO is the timeout (0 = none, so at least 1 us).
                    wait_us = 0 if deadline is None else max(1, math.ceil(wait_s * 1e6))
                    if wait_us != self._rcvtimeo_us:
                        timeval = _TIMEVAL.pack(*divmod(wait_us, 1_000_000))
                        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVTIMEO, timeval)
                        self._rcvtimeo_us = wait_us
                    data, ancillary, _, sender = sock.recvmsg(size, cmsg_bytes)
            except BlockingIOError:  # nothing waiting, or SO_RCVTIMEO ran out
                return REJECTED
            except OSError as exc:
                if not self._is_closed:
                    self.receive_error = exc  # visible to the caller; the next recv tries again
                return REJECTED
            if ancillary:
                self._note_kernel_drops(ancillary)
            if self._is_closed:
                return REJECTED
            if sender is None:
                continue  # an empty read with no sender (ICMP error, shutdown): nothing to count
            item = self._accept(data, sender)
            if item is not REJECTED:
                return item
        return REJECTED

    def _note_kernel_drops(self, ancillary: list) -> None:
        for level, kind, value in ancillary:
            if level == socket.SOL_SOCKET and kind == _SO_RXQ_OVFL:
                (total,) = _DROP_COUNT.unpack(value[: _DROP_COUNT.size])
                new = (total - self._kernel_drops) % (1 << 32)
                self._kernel_drops = total
                if new:
                    self.stats.note_dropped(new)

    def _shutdown(self) -> None:
        # Unconnected UDP sockets report ENOTCONN but a blocked recvfrom still wakes on Linux.
        with contextlib.suppress(OSError):
            self._sock.shutdown(socket.SHUT_RDWR)
        self._wake_receiver()
        if self._thread is not None:
            self._thread.join(JOIN_TIMEOUT_S)
        # receiver="caller": a woken recv leaves the socket at once; close it only after that.
        reading_done = self._rx_lock.acquire(timeout=JOIN_TIMEOUT_S)
        try:
            self._sock.close()
        finally:
            if reading_done:
                self._rx_lock.release()

    def _wake_receiver(self) -> None:
        host, port = self._sock.getsockname()[:2]
        if host in ("0.0.0.0", "::"):
            host = "127.0.0.1" if self._sock.family == socket.AF_INET else "::1"
        with (
            contextlib.suppress(OSError),
            socket.socket(self._sock.family, socket.SOCK_DGRAM) as waker,
        ):
            waker.sendto(b"", (host, port))
