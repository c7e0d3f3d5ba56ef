"""The one `Link` interface every transport implements, and the receive plumbing they share.

Threads (who reads the transport is chosen at open: ``receiver=``)
    * The caller's thread(s): `send`, `recv`, `close`, `stats.snapshot()`, `stats.note_echo`.
    * ``receiver="thread"`` (default): one receive thread per link, started at open and named
      ``link-rx <uri>``. It only reads the transport, decodes (``codec.decode`` when a Codec was
      given; the Codec is thread-safe, so the caller may keep encoding with it), updates `stats`
      and enqueues. No user code ever runs on it: there are no user callbacks. The caller
      collects items with `recv`.
    * ``receiver="caller"`` (UDP only): no receive thread. `recv` reads the socket itself, in the
      calling thread, and decodes and counts there. This spares the hand-over between two
      threads (a wake-up of the reader on every frame, the dearer the busier the machine:
      docs/experiments.md, Link latency) for a caller that reads the link from one thread, like
      the station's control loop. Frames are counted in `stats` when `recv` reads them, not when
      they arrive, so rates and ``last_frame_age_s`` are as fresh as the caller's last `recv`;
      without a fixed peer, the reply address is learnt then too. Concurrent `recv` calls are
      serialised by a lock.
      `pending()` can only say whether a datagram waits (1 or 0: it is not decoded yet).

Receive modes (chosen at open)
    * ``"queue"`` (default): a bounded FIFO. With the receive thread it holds ``queue_size``
      items; when full the OLDEST item is dropped (counted in ``stats.snapshot().dropped``) so a
      slow reader sees recent data. With ``receiver="caller"`` the queue is the kernel's socket
      receive buffer (``queue_size`` does not apply): when it is full the kernel drops the
      NEWEST datagrams; those drops are counted in ``dropped`` too (the socket's own counter,
      read by each stats snapshot), so a reader that falls behind sees it in the stats either
      way.
    * ``"latest"``: only the newest item is wanted (a setpoint or pose stream where stale values
      are useless). With the receive thread a single slot is overwritten; with
      ``receiver="caller"``, `recv` drains every datagram waiting and returns the newest valid
      one. Either way each valid item never returned counts as dropped.

Items are `firmware_protocol` Frames when a Codec was given (rejected datagrams are counted by
reason and discarded, in both receivers alike), otherwise the raw datagram bytes.

Bounded waits: `recv(timeout)` returns None after `timeout` s (``recv(None)`` waits until an item
arrives or the link is closed, which wakes it, in both receivers), `close` joins the receive
thread (or waits for a `recv` in progress to leave the socket) with a deadline, open fails
promptly with a `LinkOpenError` naming the URI.
"""

from __future__ import annotations

import atexit
import threading
import time
import weakref
from abc import ABC, abstractmethod
from collections import deque
from typing import Any

from comms.errors import LinkClosedError, LinkOpenError
from comms.stats import LinkStats
from firmware_protocol.codec import DecodeError, ReplayError

RECV_MODES = ("queue", "latest")
RECEIVERS = ("thread", "caller")
CLOSE_JOIN_TIMEOUT_S = 2.0

# Links still open at interpreter exit are closed then: a Zenoh session left open can keep the
# process from exiting, and callers that forget `close` should not pay for it with a hang.
_OPEN_LINKS: weakref.WeakSet[Link] = weakref.WeakSet()


@atexit.register
def _close_open_links() -> None:
    for link in list(_OPEN_LINKS):
        link.close()


class _Closed:
    """Marker put in the inbox by `close` so a reader waiting without a timeout wakes up."""


_CLOSED = _Closed()
REJECTED = object()  # returned by `Link._accept` for a datagram that was refused


class Inbox:
    """Bounded hand-over from the receive thread to the caller (drop-oldest or latest-value).

    A deque and a lock that is released while the deque may hold items (the scheme of
    `queue.SimpleQueue`, written out): the single producer discards from the head to keep the
    bound. Why not `queue.SimpleQueue` itself: in CPython 3.11 its ``get(timeout=...)`` waits
    forever when a signal arrives just as the timeout runs out (it then recomputes a negative
    timeout, which means "block"): a device emulator stuck in it now and then ignored SIGTERM,
    and a run of short ``get(timeout=...)`` calls under a fast SIGALRM soon hangs
    (docs/experiments.md, Link inbox). ``threading.Lock.acquire(timeout=...)`` handles that
    case; tests/unit/test_link_inbox.py checks that every wait of this Inbox ends.
    """

    def __init__(self, mode: str, size: int, stats: LinkStats) -> None:
        if mode not in RECV_MODES:
            raise ValueError(f"receive mode {mode!r}; expected one of {', '.join(RECV_MODES)}")
        if size < 1:
            raise ValueError(f"queue_size {size}; expected at least 1")
        self._items: deque[Any] = deque()
        self._may_have_items = threading.Lock()
        self._may_have_items.acquire()  # held: empty, a reader waits on it
        self._limit = 1 if mode == "latest" else size
        self._stats = stats
        self._closed = False

    def _wake(self) -> None:
        # try/except rather than contextlib.suppress: this runs for every frame.
        try:  # noqa: SIM105
            self._may_have_items.release()
        except RuntimeError:
            pass  # already released: a reader will find the items without waiting

    def put(self, item: Any) -> None:
        """Called on the receive thread only (the one producer)."""
        if self._closed:
            return  # a straggler after close must not displace the wake-up marker
        items = self._items
        items.append(item)
        while len(items) > self._limit:
            try:
                items.popleft()
            except IndexError:
                break  # the reader took it meanwhile
            self._stats.note_dropped()
        self._wake()

    def get(self, timeout: float | None) -> Any | None:
        """Next item, waiting at most `timeout` s (None: until one arrives or the link closes)."""
        items = self._items
        if not items:
            if timeout is not None and timeout <= 0:
                return None
            deadline = None if timeout is None else time.monotonic() + timeout
            while not items:
                if deadline is None:
                    self._may_have_items.acquire()
                else:
                    remaining = deadline - time.monotonic()
                    if remaining <= 0 or not self._may_have_items.acquire(timeout=remaining):
                        return None
        try:
            item = items.popleft()
        except IndexError:
            return None  # a concurrent reader took it
        if items:
            self._wake()  # more waiting: let a concurrent reader have the next one
        if item is _CLOSED:
            items.appendleft(_CLOSED)  # leave it for every later (or concurrent) reader
            self._wake()
            return None
        return item

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._items.append(_CLOSED)
            self._wake()

    def __len__(self) -> int:
        return max(len(self._items) - self._closed, 0)


class Link(ABC):
    """Send datagrams, receive decoded frames (or bytes); see the module docstring for threads."""

    # Whether the transport can be read in the caller's thread (``receiver="caller"``).
    CALLER_RECEIVER = False
    # A transport that replies to the last valid sender (UDP without a fixed peer) sets this:
    # `_accept` then records each accepted datagram's sender as `_peer` (a flag, not a hook
    # method: no call per frame where there is nothing to do).
    _reply_to_sender = False
    _peer: Any = None
    """Where a reply-to-sender transport answers (set by `_accept`); see `forget_peer`."""

    def __init__(
        self,
        uri: str,
        *,
        codec: Any | None = None,
        recv_mode: str = "queue",
        queue_size: int = 64,
        stats: LinkStats | None = None,
        receiver: str = "thread",
    ) -> None:
        if receiver not in RECEIVERS:
            raise ValueError(f"receiver {receiver!r}; expected one of {', '.join(RECEIVERS)}")
        if receiver == "caller" and not self.CALLER_RECEIVER:
            raise LinkOpenError(f"link {uri!r}: receiver='caller' is for UDP links only")
        self.uri = uri
        self.stats = stats if stats is not None else LinkStats()
        self._codec = codec
        self._inbox = Inbox(recv_mode, queue_size, self.stats)
        self.recv_mode = recv_mode
        self.receiver = receiver
        self._closed = threading.Event()
        # The same as a plain bool, read on every send and caller-mode read (cheaper than an
        # Event's is_set); written only under the close lock, together with the Event.
        self._is_closed = False
        self._close_lock = threading.Lock()
        self._thread: threading.Thread | None = None
        # The last unexpected error seen on the receive thread (a codec bug, a socket error);
        # None while all is well. Read by the caller, e.g. for a health display.
        self.receive_error: BaseException | None = None

    # -- the interface -------------------------------------------------------------------------
    def send(self, data: bytes) -> None:
        """Send one datagram (already encoded). Raises `LinkClosedError` after `close`."""
        if self._is_closed:
            raise LinkClosedError(f"link {self.uri!r} is closed")
        self._send(data if type(data) is bytes else bytes(data))
        self.stats.note_sent()

    def recv(self, timeout: float | None = None) -> Any | None:
        """The next received item, or None after `timeout` seconds (0: poll) or once closed."""
        if self.receiver == "caller":
            return self._recv_here(timeout)
        return self._inbox.get(timeout)

    def close(self) -> None:
        """Stop the receive thread and release the socket/session. Safe to call more than once."""
        with self._close_lock:
            if self._closed.is_set():
                return
            self._is_closed = True
            self._closed.set()
            _OPEN_LINKS.discard(self)
            try:
                self._shutdown()
            finally:
                if self._thread is not None and self._thread is not threading.current_thread():
                    self._thread.join(CLOSE_JOIN_TIMEOUT_S)
                self._inbox.close()

    @property
    def closed(self) -> bool:
        return self._closed.is_set()

    def forget_peer(self) -> None:
        """Forget the reply address learnt from the last valid sender, as a rebooted device's
        memory does (no effect with a fixed peer, or on transports without one)."""
        if self._reply_to_sender:
            self._peer = None

    def pending(self) -> int:
        """Items waiting to be collected with `recv`."""
        return len(self._inbox)

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- for implementations -------------------------------------------------------------------
    @abstractmethod
    def _send(self, data: bytes) -> None:
        """Put one datagram on the wire (caller's thread)."""

    @abstractmethod
    def _receive_loop(self) -> None:
        """Body of the receive thread: read until closed, passing each datagram to `_deliver`."""

    @abstractmethod
    def _shutdown(self) -> None:
        """Release the transport so `_receive_loop` returns promptly (called once, by `close`)."""

    def _recv_here(self, timeout: float | None) -> Any | None:
        """`recv` with ``receiver="caller"``: read the transport in the calling thread (only
        transports with CALLER_RECEIVER implement it)."""
        raise NotImplementedError

    def _start(self) -> None:
        if self.receiver == "thread":
            self._thread = threading.Thread(
                target=self._receive_loop, name=f"link-rx {self.uri}", daemon=True
            )
            self._thread.start()
        _OPEN_LINKS.add(self)

    def _deliver(self, data: bytes, sender: Any = None) -> bool:
        """Decode and enqueue one datagram (receive thread). Returns whether it was accepted.

        The hand-over to the reader is the last thing done, so the receive thread goes straight
        back to the transport (releasing the GIL) while the woken reader starts.
        """
        item = self._accept(data, sender)
        if item is REJECTED:
            return False
        self._inbox.put(item)
        return True

    def _accept(self, data: bytes, sender: Any = None) -> Any:
        """The item for one datagram (decoded and counted), or REJECTED (counted by reason)."""
        codec = self._codec
        if codec is None:
            self.stats.note_received(sender)
            if self._reply_to_sender:
                self._peer = sender
            return data
        try:
            frame = codec.decode(data)
        except Exception as exc:
            note_refused(self, exc)
            return REJECTED
        header = frame.header
        self.stats.note_received(header.sender_id, header.sequence)
        if self._reply_to_sender:
            self._peer = sender
        return frame


def note_refused(link: Link, exc: Exception) -> None:
    """Count a datagram the link's codec refused with `exc` (what `decode` raised)."""
    stats = link.stats
    if isinstance(exc, ReplayError):
        # Authentic but not newer: still tells whether the network reordered or duplicated.
        stats.note_rejected(exc.reason.name)
        stats.note_late(exc.frame.header.sender_id, exc.frame.header.sequence)
    elif isinstance(exc, DecodeError):
        stats.note_rejected(exc.reason.name)
    else:
        # The codec promises DecodeError only; anything else is a codec bug. Keep the link
        # receiving but make the bug visible in the stats and in `receive_error`.
        link.receive_error = exc
        stats.note_rejected("CODEC_EXCEPTION")
