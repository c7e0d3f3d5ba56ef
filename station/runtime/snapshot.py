"""What the dashboard (or a test, or a script) sees of the running station: one frozen snapshot.

The control loop builds a new `StationSnapshot` every tick and swaps it in under a lock
(copy-on-write): readers on any thread get a consistent, immutable picture without ever holding
up the loop. Values are plain Python (tuples, dicts of numbers and strings), SI units and NED
unless the name says otherwise.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class StationSnapshot:
    t_s: float = 0.0
    """Seconds since the station started."""
    state: str = "DISCONNECTED"
    readiness_reasons: tuple[str, ...] = ()
    abort_reason: str = ""
    end_reason: str = ""
    notice: str = ""
    """The last refusal or problem, in words (e.g. why arming was refused)."""
    controller: str = ""
    device_id: int | None = None
    boot_id: int | None = None
    device_state: str = ""
    watchdog: str = ""
    pose_ned: tuple[float, ...] | None = None
    """[x, y, z NED m, φ, θ, ψ rad] of the newest mocap frame."""
    trail_ned_m: tuple[tuple[float, float, float], ...] = ()
    estimate_x: tuple[float, ...] | None = None
    wind_hat_ned_mps: tuple[float, float, float] | None = None
    wind_true_ned_mps: tuple[float, float, float] | None = None
    truth_p_ned_m: tuple[float, float, float] | None = None
    command: tuple[float, float, float] | None = None
    """The last setpoint sent: (thrust_gf, delta_x_mm, delta_y_mm)."""
    applied: tuple[float, float, float] | None = None
    """What the device reports applying: (thrust_gf, delta_x_mm, delta_y_mm)."""
    rates_hz: dict[str, float] = field(default_factory=dict)
    link: dict[str, Any] = field(default_factory=dict)
    """LinkStatsSnapshot of the device link, as a dict."""
    counters: dict[str, Any] = field(default_factory=dict)
    """Rejections by reason, Nacks, vetoes, solver failures, tick overruns, ..."""
    solver: dict[str, Any] = field(default_factory=dict)
    events: tuple[str, ...] = ()
    """The most recent events in words, oldest first."""
    running: bool = True
    battery_v: float | None = None
    """The device's last reported battery voltage, V."""
    refusals: dict[str, str] = field(default_factory=dict)
    """Per operator intent (IntentKind's value: "arm", "release", "abort", "reset-abort",
    "mode"), why the station would refuse it now; "" when it would accept it."""


class SnapshotBox:
    """Holds the current snapshot; `set` from the loop thread, `get` from any thread."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._snapshot = StationSnapshot()

    def set(self, snapshot: StationSnapshot) -> None:
        with self._lock:
            self._snapshot = snapshot

    def get(self) -> StationSnapshot:
        with self._lock:
            return self._snapshot
