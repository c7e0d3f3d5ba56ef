"""Link statistics: rates, loss/reorder/duplicates from sequence numbers, RTT, rejections.

`LinkStats` is fed by a Link (sent frames on the caller's thread, received frames and rejections on
the link's receive thread) and by the caller (heartbeat echoes via `note_echo`). It is thread-safe;
`snapshot()` returns a frozen `LinkStatsSnapshot` whose `to_dict()` is plain JSON for the
dashboard. The clock is injectable (monotonic seconds) so tests can drive time; it is called on
whichever thread feeds or reads the stats, so it must be thread-safe (time.monotonic is).

Cost: `note_sent`, `note_received` and `note_late` are on the latency path of every frame, so they
only read the clock and append one entry to a log (a `deque`, whose append is atomic: no lock).
The counting (rates, per-sender sequence tracking) happens when the log is folded in: by
`snapshot()`, and by the feeding thread itself every `FOLD_EVERY` entries, which bounds the log
(a link nobody reads costs one fold per `FOLD_EVERY` frames, each entry O(1)). A Link may go one
step further on its latency path with `received_log()`: it appends the entry itself (no call of
`note_received`) and bounds the log with `fold_if_long()` where it has time, before it blocks.

Drop counts kept elsewhere (a socket's kernel counter) are added by a source registered with
`add_drop_source`, which `snapshot()` asks, so nothing is paid for them per frame.
"""

from __future__ import annotations

import threading
import time
from collections import Counter, deque
from collections.abc import Callable, Hashable
from dataclasses import asdict, dataclass, field
from typing import Protocol

# Sequence numbers further behind the newest than this are treated as a sender restart rather than
# a very late frame (a rebooted device starts counting again).
RESTART_GAP = 1024
RTT_SAMPLES = 128
FOLD_EVERY = 256  # log entries a feeding thread lets accumulate before folding them in itself


class HeartbeatEcho(Protocol):
    """The echo fields of a received Heartbeat (firmware_protocol.messages.Heartbeat)."""

    @property
    def echo_timestamp_us(self) -> int: ...
    @property
    def echo_delay_us(self) -> int: ...


class RateMeter:
    """Events per second over a sliding window, kept in fixed buckets (bounded memory)."""

    def __init__(self, window_s: float = 1.0, buckets: int = 10) -> None:
        self._width_s = window_s / buckets
        self._counts = [0] * buckets
        self._slots = [-1] * buckets
        self._window_s = window_s

    def add(self, now_s: float, count: int = 1) -> None:
        slot = int(now_s / self._width_s)
        index = slot % len(self._counts)
        if self._slots[index] != slot:
            self._slots[index] = slot
            self._counts[index] = 0
        self._counts[index] += count

    def rate(self, now_s: float) -> float:
        newest = int(now_s / self._width_s)
        oldest = newest - len(self._counts) + 1
        total = sum(c for c, s in zip(self._counts, self._slots, strict=True) if oldest <= s)
        return total / self._window_s


@dataclass
class SequenceTracker:
    """Per-sender sequence bookkeeping: which recent numbers were seen, gaps, late and repeated."""

    modulus: int
    highest: int | None = None
    received: int = 0
    expected: int = 0
    duplicates: int = 0
    reordered: int = 0
    restarts: int = 0
    _seen: set[int] = field(default_factory=set)

    def note(self, sequence: int) -> None:
        if self.highest is None:
            self._restart(sequence)
            return
        # Signed distance on the sequence circle, so wrap-around counts as "newer".
        delta = (sequence - self.highest + self.modulus // 2) % self.modulus - self.modulus // 2
        if delta > RESTART_GAP or delta < -RESTART_GAP:
            self.restarts += 1
            self._restart(sequence)
        elif delta > 0:
            self.expected += delta
            self.received += 1
            self.highest = sequence
            self._remember(sequence, sequence)
        elif sequence in self._seen:
            self.duplicates += 1
        else:
            self.reordered += 1
            self.received += 1
            self._remember(sequence, self.highest)

    @property
    def lost(self) -> int:
        return max(self.expected - self.received, 0)

    def _restart(self, sequence: int) -> None:
        # Counts from before a restart stay; a new baseline starts at this frame.
        self.highest = sequence
        self.expected += 1
        self.received += 1
        self._seen = {sequence}

    def _remember(self, sequence: int, highest: int) -> None:
        self._seen.add(sequence)
        if len(self._seen) > 2 * RESTART_GAP:
            floor = highest - RESTART_GAP
            self._seen = {s for s in self._seen if (s - floor) % self.modulus < RESTART_GAP * 2}


@dataclass(frozen=True)
class LinkStatsSnapshot:
    """One consistent reading of a link's statistics (plain values, JSON-ready via `to_dict`)."""

    frames_sent: int
    frames_received: int
    sent_per_s: float
    received_per_s: float
    lost: int
    loss_ratio: float
    reordered: int
    duplicates: int
    restarts: int
    rejected: dict[str, int]
    rejected_total: int
    dropped: int
    last_frame_age_s: float | None
    rtt_last_ms: float | None
    rtt_mean_ms: float | None
    rtt_min_ms: float | None
    rtt_max_ms: float | None
    rtt_samples: int
    per_sender: dict[str, dict[str, int]]

    def to_dict(self) -> dict:
        return asdict(self)


class LinkStats:
    """Thread-safe counters for one link; see the module docstring for who calls what."""

    def __init__(
        self,
        *,
        window_s: float = 1.0,
        sequence_modulus: int = 2**32,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._lock = threading.Lock()
        self._clock = clock
        self._modulus = sequence_modulus
        self._sent_rate = RateMeter(window_s)
        self._recv_rate = RateMeter(window_s)
        self._sent = 0
        self._received = 0
        self._dropped = 0
        self._last_rx_s: float | None = None
        self._senders: dict[Hashable, SequenceTracker] = {}
        self._rejected: Counter[str] = Counter()
        self._rtt_ms: deque[float] = deque(maxlen=RTT_SAMPLES)
        self._rtt_count = 0
        # Not yet counted (see the module docstring): send times; (time, sender, sequence), with
        # time None for a `note_late` (tracked for reorder/duplicates, not received).
        self._sent_log: deque[float] = deque()
        self._rx_log: deque[tuple[float | None, Hashable | None, int | None]] = deque()
        self._drop_sources: list[Callable[[], int]] = []

    def received_log(self) -> tuple[Callable[[tuple], None], Callable[[], float]]:
        """(append, clock) for a feeder on the latency path: ``append((clock(), sender,
        sequence))`` counts what `note_received(sender, sequence)` counts, without its call. The
        feeder must call `fold_if_long()` between such appends (off the latency path) so the log
        stays bounded as `note_received` keeps it."""
        return self._rx_log.append, self._clock

    def fold_if_long(self) -> None:
        """Fold the logs in if one holds `FOLD_EVERY` entries or more (see `received_log`)."""
        if len(self._rx_log) >= FOLD_EVERY or len(self._sent_log) >= FOLD_EVERY:
            with self._lock:
                self._fold()

    def add_drop_source(self, new_drops: Callable[[], int]) -> None:
        """Count drops kept elsewhere: `new_drops()` returns how many items were dropped since
        its previous call (e.g. from a socket's kernel counter); `snapshot()` calls it, under
        this object's lock, as does `remove_drop_source` one last time."""
        with self._lock:
            self._drop_sources.append(new_drops)

    def remove_drop_source(self, new_drops: Callable[[], int]) -> None:
        """Take the last count from `new_drops` and stop asking it (e.g. before its socket
        closes)."""
        with self._lock:
            if new_drops in self._drop_sources:
                self._drop_sources.remove(new_drops)
                self._dropped += new_drops()

    def note_sent(self) -> None:
        """A frame left the link. Called on the thread that called `Link.send`."""
        log = self._sent_log
        log.append(self._clock())
        if len(log) >= FOLD_EVERY:
            with self._lock:
                self._fold()

    def note_received(self, sender: Hashable | None = None, sequence: int | None = None) -> None:
        """A frame was accepted; `sequence` (per `sender`) feeds loss/reorder/duplicate counts."""
        log = self._rx_log
        log.append((self._clock(), sender, sequence))
        if len(log) >= FOLD_EVERY:
            with self._lock:
                self._fold()

    def note_sequence(self, sender: Hashable, sequence: int) -> None:
        """The sequence of a frame the caller decoded from a raw link (which counted it as
        received already, without one): feeds the loss/reorder/duplicate counts."""
        self.note_late(sender, sequence)

    def note_late(self, sender: Hashable, sequence: int) -> None:
        """An authentic frame arrived but was refused as a replay: it still says whether the
        network reordered or duplicated (it was not lost), without counting as received."""
        log = self._rx_log
        log.append((None, sender, sequence))
        if len(log) >= FOLD_EVERY:
            with self._lock:
                self._fold()

    def _fold(self) -> None:
        """Count the logged events, oldest first (caller holds the lock; feeders keep appending)."""
        sent_log, rx_log = self._sent_log, self._rx_log
        for _ in range(len(sent_log)):
            self._sent += 1
            self._sent_rate.add(sent_log.popleft())
        for _ in range(len(rx_log)):
            now, sender, sequence = rx_log.popleft()
            if now is not None:
                self._received += 1
                self._recv_rate.add(now)
                self._last_rx_s = now
            if sequence is not None:
                tracker = self._senders.get(sender)
                if tracker is None:
                    tracker = self._senders[sender] = SequenceTracker(self._modulus)
                tracker.note(sequence)

    def note_rejected(self, reason: str) -> None:
        """A datagram failed to decode; `reason` is the codec's Reject name (e.g. CRC_MISMATCH)."""
        with self._lock:
            self._rejected[reason] += 1

    def note_dropped(self, count: int = 1) -> None:
        """Received items discarded: the queue was full, or superseded in latest mode."""
        with self._lock:
            self._dropped += count

    def note_echo(self, sent_timestamp_us: int, now_us: int, held_us: int = 0) -> float:
        """A heartbeat echo came back: RTT = now_us - sent_timestamp_us - held_us. Returns ms.

        Called by the caller on its own thread, with the timestamp it put in its heartbeat (the
        echo's echo_timestamp_us), the time the echo arrived on the same clock, and how long the
        peer held our heartbeat before answering (echo_delay_us). A negative RTT (clock mix-up)
        raises ValueError.
        """
        rtt_us = now_us - sent_timestamp_us - held_us
        if rtt_us < 0:
            raise ValueError(f"heartbeat echo from the future: sent {sent_timestamp_us} > {now_us}")
        with self._lock:
            self._rtt_ms.append(rtt_us / 1000.0)
            self._rtt_count += 1
        return rtt_us / 1000.0

    def note_heartbeat(self, heartbeat: HeartbeatEcho, now_us: int) -> float | None:
        """Feed a received Heartbeat's echo fields (echo_timestamp_us, echo_delay_us); returns the
        RTT in ms, or None while the peer has not echoed one of ours yet (echo_timestamp_us 0)."""
        sent_us = heartbeat.echo_timestamp_us
        if not sent_us:
            return None
        return self.note_echo(sent_us, now_us, heartbeat.echo_delay_us)

    def snapshot(self) -> LinkStatsSnapshot:
        with self._lock:
            self._fold()
            for new_drops in self._drop_sources:
                self._dropped += new_drops()
            now = self._clock()
            trackers = list(self._senders.items())
            lost = sum(t.lost for _, t in trackers)
            expected = sum(t.expected for _, t in trackers)
            rtt = list(self._rtt_ms)
            return LinkStatsSnapshot(
                frames_sent=self._sent,
                frames_received=self._received,
                sent_per_s=self._sent_rate.rate(now),
                received_per_s=self._recv_rate.rate(now),
                lost=lost,
                loss_ratio=lost / expected if expected else 0.0,
                reordered=sum(t.reordered for _, t in trackers),
                duplicates=sum(t.duplicates for _, t in trackers),
                restarts=sum(t.restarts for _, t in trackers),
                rejected=dict(self._rejected),
                rejected_total=sum(self._rejected.values()),
                dropped=self._dropped,
                last_frame_age_s=None if self._last_rx_s is None else now - self._last_rx_s,
                rtt_last_ms=rtt[-1] if rtt else None,
                rtt_mean_ms=sum(rtt) / len(rtt) if rtt else None,
                rtt_min_ms=min(rtt) if rtt else None,
                rtt_max_ms=max(rtt) if rtt else None,
                rtt_samples=self._rtt_count,
                per_sender={
                    str(sender): {
                        "received": t.received,
                        "lost": t.lost,
                        "reordered": t.reordered,
                        "duplicates": t.duplicates,
                        "restarts": t.restarts,
                    }
                    for sender, t in trackers
                },
            )
