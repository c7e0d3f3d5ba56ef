"""Fault injection for one emulator run: a lossy, late, duplicating, reordering link; mocap
dropouts; device reboots; the wind scenario. Seeded, so a run with the same seed repeats.

`FaultConfig` is a frozen dataclass (the command line loads it strictly from TOML with
station.common.settings; sim_device may not import station, so validation of values lives here):

    wind = "headwind-0.5"        # a scenario of sim_device/wind.py (default "calm")
    reboot_at_s = [4.0]          # the device reboots at these emulator times (s since start)
    mocap_gaps = [[2.0, 0.2]]    # [after the release s, length s]: no mocap frame in that span
    battery_drop_v = 0.6         # a run-down battery: every reading this much lower (V)
    start_offset_ned_m = [0.5, 0.0, 0.0]  # the vehicle starts this far from the releaser (NED m)
    [uplink]                     # station -> device frames; [downlink] for device -> station
    loss_percent = 5.0           # long-run fraction of frames lost
    burst_frames = 3.0           # mean length of a loss burst (0, the default: independent)
    latency_ms = 20.0            # added one-way delay
    jitter_ms = 5.0              # extra delay, uniform in [0, jitter_ms]; order is kept
    duplicate_percent = 1.0      # frames delivered twice (the copy a little later)
    reorder_percent = 1.0        # frames held back reorder_delay_ms so later ones overtake
    reorder_delay_ms = 30.0
    [mocap]
    dropout_percent = 2.0        # long-run fraction of mocap frames lost
    dropout_burst_frames = 5.0   # mean dropout length in frames
    latency_ms = 5.0
    jitter_ms = 1.0

Loss follows the Gilbert–Elliott model in its two-state Gilbert form: a Good state that loses
nothing and a Bad state that loses every frame, with P(Bad→Good) = 1/burst_frames and
P(Good→Bad) chosen so the stationary loss is loss_percent. `burst_frames = 0` (the default) is
independent loss, each frame lost with probability loss_percent (the Gilbert chain with
P(Bad→Good) = 1 − loss: bursts of 1/(1 − loss) frames on average). A mean burst shorter than
loss/(1 − loss) frames cannot give that loss (the good runs would have to be shorter than one
frame) and is refused; at 50 % loss a burst of exactly 1 would be strict alternation.
`FaultyChannel` applies a LinkFaults to a stream of datagrams on the caller's clock (pure,
clock-free: time is passed in).
"""

from __future__ import annotations

import heapq
import math
import random
from dataclasses import dataclass, field


def _check(owner: str, name: str, value: float, low: float, high: float = math.inf) -> None:
    if not (math.isfinite(value) and low <= value <= high):
        bound = f"≥ {low}" if high == math.inf else f"{low}..{high}"
        raise ValueError(f"{owner}.{name} = {value!r}: expected a number {bound}")


@dataclass(frozen=True)
class LinkFaults:
    """Faults on one direction of the device link (see the module docstring)."""

    loss_percent: float = 0.0
    burst_frames: float = 0.0
    latency_ms: float = 0.0
    jitter_ms: float = 0.0
    duplicate_percent: float = 0.0
    reorder_percent: float = 0.0
    reorder_delay_ms: float = 30.0

    def __post_init__(self) -> None:
        _check("LinkFaults", "loss_percent", self.loss_percent, 0.0, 99.0)
        if self.burst_frames != 0.0:
            _check("LinkFaults", "burst_frames", self.burst_frames, 1.0)
            loss = self.loss_percent / 100.0
            shortest = loss / (1.0 - loss)
            if self.burst_frames < shortest:
                raise ValueError(
                    f"LinkFaults.burst_frames = {self.burst_frames!r}: at {self.loss_percent:g} %"
                    f" loss a burst lasts at least {shortest:.3g} frames on average"
                    " (0: independent losses)"
                )
        for name in ("latency_ms", "jitter_ms", "reorder_delay_ms"):
            _check("LinkFaults", name, getattr(self, name), 0.0)
        for name in ("duplicate_percent", "reorder_percent"):
            _check("LinkFaults", name, getattr(self, name), 0.0, 100.0)

    @property
    def active(self) -> bool:
        """Whether this changes anything (an inactive channel passes frames through at once)."""
        return any(
            value > 0
            for value in (
                self.loss_percent,
                self.latency_ms,
                self.jitter_ms,
                self.duplicate_percent,
                self.reorder_percent,
            )
        )


@dataclass(frozen=True)
class MocapFaults:
    """Mocap stream imperfections beyond its noise (the emulator's defaults: 5 ms, 1 ms)."""

    dropout_percent: float = 0.0
    dropout_burst_frames: float = 1.0
    latency_ms: float = 5.0
    jitter_ms: float = 1.0

    def __post_init__(self) -> None:
        _check("MocapFaults", "dropout_percent", self.dropout_percent, 0.0, 99.0)
        _check("MocapFaults", "dropout_burst_frames", self.dropout_burst_frames, 1.0)
        _check("MocapFaults", "latency_ms", self.latency_ms, 0.0)
        _check("MocapFaults", "jitter_ms", self.jitter_ms, 0.0)

    @property
    def burst_start_probability(self) -> float:
        """P(a dropout burst starts at a frame) giving the stationary dropout fraction f.

        Renewal argument: good runs last (1 − p)/p frames on average, bursts L frames, so
        f = pL / (pL + 1 − p), i.e. p = f / (L(1 − f) + f).
        """
        f = self.dropout_percent / 100.0
        length = self.dropout_burst_frames
        return f / (length * (1.0 - f) + f)


@dataclass(frozen=True)
class FaultConfig:
    """Everything that goes wrong in one run (all off by default)."""

    wind: str = "calm"
    reboot_at_s: tuple[float, ...] = ()
    uplink: LinkFaults = field(default_factory=LinkFaults)
    downlink: LinkFaults = field(default_factory=LinkFaults)
    mocap: MocapFaults = field(default_factory=MocapFaults)
    mocap_gaps: tuple[tuple[float, float], ...] = ()
    """(start, length) in s, the start counted from the release: no mocap frame is captured in
    that span (a marker occluded, the mocap PC stalled), so a test can time the station's
    ride-through, hold and abort."""
    battery_drop_v: float = 0.0
    """A run-down battery: the device reports every voltage this much lower than a charged one
    (sim_device/world.py: 4.1 V at rest), so readiness can be seen to refuse it."""
    start_offset_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """The vehicle starts (held, at rest) this far from the releaser, NED m: someone left it
    aside, so readiness can be seen to refuse a vehicle off the release pose."""

    def __post_init__(self) -> None:
        for t in self.reboot_at_s:
            _check("FaultConfig", "reboot_at_s[]", t, 0.0)
        _check("FaultConfig", "battery_drop_v", self.battery_drop_v, 0.0, 4.0)
        if len(self.start_offset_ned_m) != 3:
            raise ValueError("FaultConfig.start_offset_ned_m: expected [north, east, down] m")
        for v in self.start_offset_ned_m:
            _check("FaultConfig", "start_offset_ned_m[]", v, -100.0, 100.0)
        for start, length in self.mocap_gaps:
            _check("FaultConfig", "mocap_gaps[] start", start, 0.0)
            _check("FaultConfig", "mocap_gaps[] length", length, 1e-3)

    def in_mocap_gap(self, since_release_s: float) -> bool:
        """Whether a frame captured `since_release_s` after the release falls in a gap."""
        return any(start <= since_release_s < start + n for start, n in self.mocap_gaps)


class GilbertElliottLoss:
    """Per-frame loss decisions of the two-state Gilbert model (see the module docstring)."""

    def __init__(self, loss_percent: float, burst_frames: float, rng: random.Random) -> None:
        loss = loss_percent / 100.0
        self._p_bad_to_good = 1.0 / burst_frames if burst_frames else 1.0 - loss
        self._p_good_to_bad = loss * self._p_bad_to_good / (1.0 - loss) if loss > 0 else 0.0
        self._bad = False
        self._rng = rng

    def lose(self) -> bool:
        """Advance one frame; whether it is lost."""
        draw = self._rng.random()
        if self._bad:
            self._bad = draw >= self._p_bad_to_good
        else:
            self._bad = draw < self._p_good_to_bad
        return self._bad


class FaultyChannel:
    """Datagrams in, datagrams out later (or never, or twice); time in integer microseconds."""

    def __init__(self, faults: LinkFaults, rng: random.Random) -> None:
        self.faults = faults
        self._rng = rng
        self._loss = GilbertElliottLoss(faults.loss_percent, faults.burst_frames, rng)
        self._queue: list[tuple[int, int, bytes]] = []
        self._order = 0
        self._last_in_order_us = -1
        self.lost = 0
        self.duplicated = 0
        self.reordered = 0

    def push(self, data: bytes, now_us: int) -> None:
        f = self.faults
        if not f.active:
            self._schedule(now_us, data)
            return
        # Draw every random number for every frame so one fault's setting does not shift another's.
        lost = self._loss.lose()
        jitter_us = self._rng.uniform(0.0, f.jitter_ms * 1000.0)
        duplicate = self._rng.random() * 100.0 < f.duplicate_percent
        reorder = self._rng.random() * 100.0 < f.reorder_percent
        copy_jitter_us = self._rng.uniform(0.0, max(f.jitter_ms, 1.0) * 1000.0)
        if lost:
            self.lost += 1
            return
        due = now_us + round(f.latency_ms * 1000.0 + jitter_us)
        if reorder:
            self.reordered += 1
            due += round(f.reorder_delay_ms * 1000.0)
        else:
            due = max(due, self._last_in_order_us)  # jitter delays, it does not reorder
            self._last_in_order_us = due
        self._schedule(due, data)
        if duplicate:
            self.duplicated += 1
            self._schedule(due + round(copy_jitter_us), data)

    def _schedule(self, due_us: int, data: bytes) -> None:
        heapq.heappush(self._queue, (due_us, self._order, data))
        self._order += 1

    def next_due_us(self) -> int | None:
        return self._queue[0][0] if self._queue else None

    def pop_due(self, now_us: int) -> list[bytes]:
        """Datagrams whose delivery time has come, in delivery order."""
        out = []
        while self._queue and self._queue[0][0] <= now_us:
            out.append(heapq.heappop(self._queue)[2])
        return out

    def __len__(self) -> int:
        return len(self._queue)
