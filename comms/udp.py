"""UDP transport: one bound socket, a fixed peer or "reply to the last valid sender".

See `comms.uri` for the URI and `comms.link` for the threads. The receive thread blocks in a
plain ``recvfrom`` (no poll before each read: lowest latency); `close` wakes it with ``shutdown``
and, as a second wake-up, an empty datagram addressed to the socket itself, then joins it with a
deadline.

With ``receiver="caller"`` there is no receive thread: `recv` blocks in one read per datagram in
the caller's thread (``recv`` with a fixed peer, ``recvfrom`` when the sender is needed for the
reply), its timeout given to the kernel (``SO_RCVTIMEO``, set only when it changes; a poll is a
``MSG_DONTWAIT`` read), so a frame costs the same system calls as a raw socket's, and after the
read only what the frame needs runs (the codec, one log entry for the stats). On Linux the
datagrams the kernel dropped for a full buffer are added to ``stats.dropped`` from the socket's
own counter (``SO_MEMINFO``), read when the stats are snapshotted and once more before the socket
closes, so a frame pays nothing for it. `close` wakes a blocked `recv` the same two ways and waits
(with a deadline) for it to leave the socket before closing it, so the descriptor is never closed
under a reader.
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
from comms.link import REJECTED, Link, note_refused
from comms.uri import UdpSpec
from firmware_protocol.codec import MAX_FRAME_BYTES, Codec

RECV_BUFFER_BYTES = 65535
JOIN_TIMEOUT_S = 1.0
# SO_MEMINFO (Linux >= 4.6; Python does not name it): the socket's memory counters, of which
# SK_MEMINFO_DROPS (the ninth u32) counts the datagrams the kernel dropped for this socket.
_SO_MEMINFO = getattr(socket, "SO_MEMINFO", 55 if sys.platform.startswith("linux") else None)
_MEMINFO = struct.Struct("=9I")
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
        self._kernel_drops: int | None = None  # SK_MEMINFO_DROPS as last read (None: never)
        if self.receiver == "caller" and _SO_MEMINFO is not None:
            self._new_kernel_drops()  # the baseline; None still if the kernel has no SO_MEMINFO
            if self._kernel_drops is not None:
                self.stats.add_drop_source(self._new_kernel_drops)
        self._start()

    @property
    def local_address(self) -> tuple:
        """The bound (host, port), useful after binding port 0."""
        return self._sock.getsockname()

    @property
    def peer(self) -> tuple | None:
        """Where `send` goes: the fixed peer, or the last valid sender (None before any)."""
        return self._peer

    def send(self, data: bytes) -> None:
        """`Link.send` with `_send` written out: what runs before the datagram leaves is on the
        latency path of every frame (one call fewer there)."""
        peer = self._peer
        if self._is_closed or peer is None:
            super().send(data)  # raises what is wrong (closed, no peer)
            return
        try:
            self._sock.sendto(data if type(data) is bytes else bytes(data), peer)
        except OSError as exc:
            raise self._send_error(data, exc) from exc
        self.stats.note_sent()

    def _send(self, data: bytes) -> None:
        peer = self._peer
        if peer is None:
            raise NoPeerError(
                f"link {self.uri!r}: no peer yet (no peer= in the URI and nothing valid received)"
            )
        try:
            self._sock.sendto(data, peer)
        except OSError as exc:
            raise self._send_error(data, exc) from exc

    def _send_error(self, data: bytes, exc: OSError) -> LinkSendError:
        return LinkSendError(f"link {self.uri!r}: sending {len(data)} bytes failed: {exc}")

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
        needs (it is on the latency path): `Link._accept` written out, the stats entry appended
        directly (`LinkStats.received_log`)."""
        sock, size, stats = self._sock, self._recv_bytes, self.stats
        # With a fixed peer the sender is not needed: ``recv`` builds no address for it.
        fixed_peer = not self._reply_to_sender
        codec = self._codec
        decode = None if codec is None else codec.decode
        log_received, clock = stats.received_log()
        # The sender's address; True with a fixed peer (not asked for), None after an empty read.
        sender: Any
        while not self._is_closed:
            stats.fold_if_long()
            try:
                if deadline is not None and (wait_s := deadline - time.monotonic()) <= 0:
                    if fixed_peer:
                        data, sender = sock.recv(size, _DONTWAIT), True
                    else:
                        data, sender = sock.recvfrom(size, _DONTWAIT)
                else:
                    # The kernel's SO_RCVTIMEO is the timeout (0 = none, so at least 1 us).
                    wait_us = 0 if deadline is None else max(1, math.ceil(wait_s * 1e6))
                    if wait_us != self._rcvtimeo_us:
                        timeval = _TIMEVAL.pack(*divmod(wait_us, 1_000_000))
                        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVTIMEO, timeval)
                        self._rcvtimeo_us = wait_us
                    if fixed_peer:
                        data, sender = sock.recv(size), True
                    else:
                        data, sender = sock.recvfrom(size)
            except BlockingIOError:  # nothing waiting, or SO_RCVTIMEO ran out
                return REJECTED
            except OSError as exc:
                if not self._is_closed:
                    self.receive_error = exc  # visible to the caller; the next recv tries again
                return REJECTED
            if self._is_closed:
                return REJECTED
            if sender is None:
                continue  # an empty read with no sender (ICMP error, shutdown): nothing to count
            if decode is None:
                log_received((clock(), None if fixed_peer else sender, None))
                if not fixed_peer:
                    self._peer = sender
                return data
            try:
                frame = decode(data)
            except Exception as exc:
                note_refused(self, exc)
                continue
            header = frame.header
            log_received((clock(), header.sender_id, header.sequence))
            if not fixed_peer:
                self._peer = sender
            return frame
        return REJECTED

    def _new_kernel_drops(self) -> int:
        """Datagrams the kernel dropped for this socket since the last call (a drop source of
        `stats`, called under its lock); 0 once the socket is closed."""
        if _SO_MEMINFO is None:  # not registered then (see __init__)
            return 0
        try:
            total = _MEMINFO.unpack(self._sock.getsockopt(socket.SOL_SOCKET, _SO_MEMINFO, 36))[8]
        except (OSError, struct.error):
            return 0
        last, self._kernel_drops = self._kernel_drops, total
        return 0 if last is None else (total - last) % (1 << 32)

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
            self.stats.remove_drop_source(self._new_kernel_drops)  # its last count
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
