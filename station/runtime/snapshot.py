"""What the dashboard (or a test, or a script) sees of the running station: one frozen snapshot.

The control loop builds a new `StationSnapshot` every tick and swaps it in under a lock
(copy-on-write): readers on any thread get a consistent, immutable picture without ever holding
up the loop. Values are plain Python (tuples, dicts of numbers and strings), SI units and NED
unless the name says otherwise.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from firmware_protocol.state import EULER, P_NED

NAN = math.nan
RECENT_TICKS = 40
"""Ticks kept in `StationSnapshot.recent_ticks`: 1 s at 40 Hz, so a dashboard reading the
snapshot at 10-15 Hz (or pausing for a slow frame) misses none of them."""


@dataclass(frozen=True)
class DrawnFan:
    """A fan of the wind being flown, as the dashboard's scene draws it (NED, m): where it
    stands, where it blows, and its plane jet's widening (sim_device/wind.py's FanJet)."""

    position_ned_m: tuple[float, float, float]
    direction_ned: tuple[float, float]
    label: str
    outlet_half_width_m: float = 0.15
    spread_rate: float = 0.11
    slot_height_m: float = 1.0


class WindSample(NamedTuple):
    """The wind where the vehicle was, for the scene's map of the wind met (NED)."""

    p_ned_m: tuple[float, float, float]
    wind_hat_ned_mps: tuple[float, float, float]
    wind_true_ned_mps: tuple[float, float, float] | None


class TickRow(NamedTuple):
    """One control tick's figures for the dashboard's time plots; NaN where there is none (no
    pose yet, no telemetry, no command sent this tick, no ground truth)."""

    t_s: float
    """Seconds since the station started."""
    y_m: float
    """Lateral offset, mocap (NED y)."""
    psi_rad: float
    """Heading, mocap."""
    altitude_m: float
    """Height above the floor, mocap (−NED z)."""
    thrust_cmd_gf: float
    """The setpoint sent this tick (NaN: none sent: not flying, ended, aborted)."""
    delta_x_cmd_mm: float
    delta_y_cmd_mm: float
    thrust_applied_gf: float
    """What the device reports applying (its latest telemetry)."""
    delta_x_applied_mm: float
    delta_y_applied_mm: float
    thrust_model_gf: float
    """The actuator model's output (the reported output through the vehicle's lags): what
    the estimator takes to have acted."""
    delta_x_model_mm: float
    delta_y_model_mm: float
    wind_hat_n_mps: float
    """The estimate's wind, NED."""
    wind_hat_e_mps: float
    wind_hat_d_mps: float
    wind_true_n_mps: float
    """The ground truth's wind at the vehicle (emulator only), NED."""
    wind_true_e_mps: float
    wind_true_d_mps: float
    solve_ms: float
    """Estimator plus controller solve time this tick (NaN: neither ran)."""
    late_ms: float
    """How late this tick started against its schedule."""
    rtt_ms: float
    """The device link's latest round trip."""
    link_lost: float
    """Device frames lost so far (the link's count)."""
    link_received: float
    """Device frames received so far."""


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
    # -- for the dashboard's plots, scene and instruments (issue 11) --------------------------
    trail_count: int = 0
    """Poses ever added to the trail: it keeps counting once `trail_ned_m` is full and scrolls,
    so a reader can tell a new trail from the same one."""
    recent_ticks: tuple[TickRow, ...] = ()
    """The last RECENT_TICKS ticks' figures, oldest first (see TickRow)."""
    plan_ned_m: tuple[tuple[float, float, float], ...] = ()
    """The controller's predicted path from this tick on (NED m), () where none is in force
    (no controller step this tick, a controller without a prediction); after a failed solve,
    the last good plan the MPC still flies, shortened by a step a tick."""
    phase: str = ""
    """The flight core's phase of the last tick: armed, takeoff, control, ended, aborted ("":
    not stepped since the last release)."""
    flight_t_s: float | None = None
    """Seconds since the release of the flight in progress or the last one; None before any."""
    flight_over: bool = False
    """The flight of `flight_t_s` has ended or been aborted (its timer stopped)."""
    command_in_force: bool = False
    """Whether `command` is what the station is sending now (False once the flight has ended or
    been aborted, or the state machine left ARMED/FLYING: then `command` is only the last one)."""
    command_age_s: float | None = None
    """How long ago `command` was sent."""
    link_age_s: float | None = None
    """Since the newest device frame (None: none yet)."""
    telemetry_age_s: float | None = None
    """Since the newest Telemetry frame (None: none yet)."""
    mocap_age_s: float | None = None
    """Since the newest mocap pose (None: none yet)."""
    truth_age_s: float | None = None
    """Since the newest ground-truth record (None: none, e.g. a real vehicle)."""
    lateral_limit_m: float | None = None
    """The |y| at which the safety supervisor aborts."""
    fans: tuple[DrawnFan, ...] | None = None
    """The fans of the wind the vehicle flies (simulation: the emulator's wind; () none, e.g.
    calm); None where the station does not know its wind (a real vehicle): the dashboard then
    draws the fan its `wind` names, if any."""
    wind_track: tuple[WindSample, ...] | None = None
    """Every estimate of the flight at `flight_t_s` so far, where the vehicle was, oldest first,
    when the source has them all at once (a replay: after a seek the scene's wind map is
    rebuilt from them); None: the scene samples the snapshots it sees (the live station)."""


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


def _three(values: Any) -> tuple[float, float, float]:
    if values is None:
        return (NAN, NAN, NAN)
    a, b, c = values
    return (float(a), float(b), float(c))


def tick_row(
    t_s: float,
    *,
    pose_ned: Any = None,
    command: Any = None,
    applied: Any = None,
    model: Any = None,
    wind_hat_ned_mps: Any = None,
    wind_true_ned_mps: Any = None,
    solve_ms: float = NAN,
    late_ms: float = NAN,
    link: dict[str, Any] | None = None,
) -> TickRow:
    """The TickRow of one tick from what a shell has at hand (None: not there); `command`,
    `applied` and `model` in the wire's units (gf, mm, mm), `link` a LinkStatsSnapshot dict."""
    if pose_ned is None:
        y, psi, altitude = NAN, NAN, NAN
    else:
        _, y, down = (float(v) for v in pose_ned[P_NED])
        psi, altitude = float(pose_ned[EULER][2]), -down
    link = link or {}
    rtt = link.get("rtt_last_ms")
    return TickRow(
        t_s, y, psi, altitude, *_three(command), *_three(applied), *_three(model),
        *_three(wind_hat_ned_mps), *_three(wind_true_ned_mps), solve_ms, late_ms,
        NAN if rtt is None else float(rtt), float(link.get("lost", NAN)),
        float(link.get("frames_received", NAN)),
    )  # fmt: skip
