"""A flight log played back as the station's snapshots: what `rgblimp replay` serves the dashboard.

    replay = LogReplay(load_recording("flight.mcap"), speed=1.0)
    replay.snapshot()        # the StationSnapshot at the replay clock's time (the dashboard's read)
    replay.snapshot_at(t_s)  # at any log time
    replay.play(); replay.pause(); replay.seek(t_s); replay.set_speed(2.0)

The dashboard (ui/dashboard.py) reads a `LogReplay` as it reads a running station: `snapshot()`
and `submit()`; `submit` commands nothing (a recorded flight has no vehicle to command) and only
counts the intent. Times are the log's own: the records' `t_s`, the station's seconds since it
started (a lockstep log: since the release); the Foxglove plan, which has no `t_s`, is placed by
its MCAP log time against the /mocap records' (the same clock's instants).

What a snapshot at log time t holds, rebuilt from the records at or before t (the station's
view then; a record is never taken from after t):
- the pose: the last /mocap pose at or before t (at most one frame, 1/60 s, older than t), the
  trail the last `TRAIL_S` of poses; the estimate, its wind, the true wind, the last Telemetry
  (applied output, battery, device state), the last setpoint sent and its age; the plan (the
  /foxglove/plan line, 10 Hz) while FLYING in the control phase;
- the state, abort and end reasons from the /events texts (`A -> B: reason`; a lockstep log,
  which has none, is FLYING from "released" to its last event); the last `RECENT_EVENTS`
  events; the flight timer from the /command records' `t_flight_s`;
- `recent_ticks`: one TickRow per `TICK_S` of log time over the last `REFILL_S` before t, not
  just the last second: the dashboard's plots start afresh when time goes back (a seek back) and
  then hold what the snapshot gave them, so each snapshot carries the whole window the plots
  show (their 20 s, ui/plots.py). Not in the log, so NaN in the rows: the tick's lateness, the
  link's round trip and loss, the actuator model's output; the solve time is the estimator's.
Readiness is not in the log: a replay's snapshot has no readiness reasons; `notice` says so.

The clock (`ReplayClock`) runs at `speed` log seconds per second of the given monotonic clock
while playing, stops at the log's end, and holds still while paused. Threads: `play`, `pause`,
`seek`, `set_speed` may be called from any thread (viser's callbacks) and take a lock;
`snapshot` from any thread.
"""

from __future__ import annotations

import math
import re
import threading
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from firmware_protocol.messages import DeviceState, WatchdogState
from station.common.errors import UserError
from station.common.log_reader import read_flight_log
from station.runtime.flight_state import Intent
from station.runtime.snapshot import DrawnFan, StationSnapshot, TickRow, WindSample

TICK_S = 0.025
"""The rows' spacing: the station's control period."""
REFILL_S = 21.0
"""Log time of rows in every snapshot: the plots' 20 s window and a tick's margin."""
TRAIL_S = 20.0
TRAIL_POINTS = 800
"""The trail: the last 20 s of poses, at most this many points (the live station's)."""
RECENT_EVENTS = 50
POSE_STALE_S = 0.5
"""A pose (or telemetry, truth, estimate) older than this is not shown in a tick's row (the
safety supervisor's mocap timeout)."""
SENT_NOW_S = 0.06
"""A setpoint this recent is the tick's command (the station sends one every 25 ms tick in
flight; two ticks and a little jitter)."""
PLAN_STALE_S = 0.25
"""The plan is logged at 10 Hz; one older than this is not in force."""
_TRANSITION = re.compile(r"^([A-Z_]+) -> ([A-Z_]+)(?:: (.*))?$")
NOTICE = "replay of a flight log: nothing is commanded; readiness is not recorded in the log"


@dataclass(frozen=True)
class Series:
    """Records of one kind at their log times, oldest first: `values[i]` at `t_s[i]`."""

    t_s: np.ndarray
    values: np.ndarray

    def index(self, t_s: float) -> int:
        """The last record at or before `t_s`, -1 if none."""
        return int(np.searchsorted(self.t_s, t_s, side="right")) - 1

    def indices(self, t_s: np.ndarray) -> np.ndarray:
        return np.searchsorted(self.t_s, t_s, side="right") - 1


def _series(rows: Sequence[tuple[float, Sequence[Any]]], width: int) -> Series:
    if not rows:
        return Series(np.zeros(0), np.zeros((0, width)))
    rows = sorted(rows, key=lambda r: r[0])
    t = np.array([r[0] for r in rows], dtype=float)
    values = np.array([[math.nan if v is None else v for v in r[1]] for r in rows], dtype=float)
    return Series(t, values.reshape(len(rows), width))


@dataclass(frozen=True)
class Transition:
    t_s: float
    before: str
    after: str
    reason: str


@dataclass(frozen=True)
class Flight:
    release_t_s: float
    end_t_s: float
    wind_track: tuple[WindSample, ...] = ()
    """Each estimate of the flight where the vehicle was (the last pose at its time)."""
    wind_t_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """The estimates' times."""


@dataclass(frozen=True)
class Recording:
    """A flight log's records, indexed by log time (`load_recording`)."""

    path: str
    start_s: float
    end_s: float
    mocap: Series
    """pose_ned (6)."""
    estimate: Series
    """x (12), wind_ned_mps (3), solve_time_ms (1)."""
    estimate_status: tuple[str, ...]
    command: Series
    """thrust_gf, delta_x_mm, delta_y_mm, t_flight_s (NaN: none)."""
    command_phase: tuple[str, ...]
    telemetry: Series
    """thrust_gf, delta_x_mm, delta_y_mm, battery_v, state, watchdog."""
    device: Series
    """Every device frame (for the link's age): no values."""
    identity: Series
    """device_id, boot_id."""
    truth: Series
    """wind_ned_mps (3), p_ned_m (3)."""
    events: tuple[tuple[float, str], ...]
    transitions: tuple[Transition, ...]
    flights: tuple[Flight, ...]
    plan_t_s: np.ndarray
    plans: tuple[tuple[tuple[float, float, float], ...], ...]
    lateral_limit_m: float | None
    ticks: tuple[TickRow, ...]
    """One row every TICK_S from start_s to end_s (`tick_rows`)."""
    tick_t_s: np.ndarray
    """The rows' times."""


def load_recording(path: str | Path) -> Recording:
    """The flight log at `path`, indexed; UserError, worded, for a missing, unreadable, corrupt
    or non-flight file."""
    timed = read_flight_log(path)
    try:
        return _recording(str(path), timed)
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise UserError(f"{path}: a record of this log is not a station record ({exc!r})") from None


def _t(record: dict[str, Any], key: str = "t_s") -> float:
    value = record.get(key)
    return math.nan if value is None else float(value)


def _recording(path: str, timed: dict[str, list[tuple[int, dict[str, Any]]]]) -> Recording:
    rec = {topic: [r for _, r in rows] for topic, rows in timed.items()}
    poses = [(_t(r), r["pose_ned"]) for r in rec.get("/mocap", []) if r.get("pose_ned")]
    poses = [(t, pose) for t, pose in poses if math.isfinite(t)]
    if not poses:
        found = ", ".join(sorted(topic for topic, rows in timed.items() if rows)) or "none"
        raise UserError(
            f"{path}: no mocap pose in this log, so nothing to replay: not a flight log of"
            f" `rgblimp fly --log` or `rgblimp station --log` (topics with records: {found})"
        )
    mocap = _series(poses, 6)
    est_rows = sorted(rec.get("/estimate", []), key=_t)
    estimate = _series(
        [(_t(r), [*r["x"], *r["wind_ned_mps"], r.get("solve_time_ms")]) for r in est_rows], 16
    )
    cmd_rows = sorted(rec.get("/command", []), key=_t)
    command = _series([(_t(r), [r["thrust_gf"], r["delta_x_mm"], r["delta_y_mm"],
                                r.get("t_flight_s")]) for r in cmd_rows], 4)  # fmt: skip
    frames = rec.get("/telemetry", [])
    tel_rows = [r for r in frames if r.get("type") == "Telemetry"]
    telemetry = _series([(_t(r), [r["thrust_gf"], r["delta_x_mm"], r["delta_y_mm"],
                                  r["battery_v"], r["state"], r["watchdog"]])
                         for r in tel_rows], 6)  # fmt: skip
    device = _series([(_t(r), ()) for r in frames], 0)
    identity = _series([(_t(r), [r["device_id"], r["boot_id"]]) for r in frames
                        if r.get("type") == "Identity"], 2)  # fmt: skip
    truth = _series([(_t(r, "received_t_s") if "received_t_s" in r else _t(r),
                      [*r["wind_ned_mps"], *r["p_ned_m"]]) for r in rec.get("/truth", [])],
                    6)  # fmt: skip
    events = tuple(sorted(((_t(r), str(r.get("text", ""))) for r in rec.get("/events", [])),
                          key=lambda e: e[0]))  # fmt: skip
    times = [mocap.t_s[0], mocap.t_s[-1]] + [t for t, _ in events if math.isfinite(t)]
    times += [s.t_s[i] for s in (estimate, command) if len(s.t_s) for i in (0, -1)]
    start, end = float(min(times)), float(max(times))
    transitions = _transitions(events)
    flights = tuple(_with_wind(f, estimate, mocap, truth)
                    for f in _flights(command, events, transitions))  # fmt: skip
    plan_t, plans = _plans(timed)
    recording = Recording(
        path=path, start_s=start, end_s=end, mocap=mocap, estimate=estimate,
        estimate_status=tuple(str(r.get("status", "")) for r in est_rows), command=command,
        command_phase=tuple(str(r.get("phase", "")) for r in cmd_rows), telemetry=telemetry,
        device=device, identity=identity, truth=truth, events=events, transitions=transitions,
        flights=flights, plan_t_s=plan_t, plans=plans,
        lateral_limit_m=_lateral_limit(rec.get("/foxglove/arena", [])), ticks=(),
        tick_t_s=np.zeros(0),
    )  # fmt: skip
    ticks = tick_rows(recording)
    tick_t = np.array([row.t_s for row in ticks])
    return Recording(**{**recording.__dict__, "ticks": ticks, "tick_t_s": tick_t})


def _transitions(events: Sequence[tuple[float, str]]) -> tuple[Transition, ...]:
    """The state machine's changes ("A -> B: reason"); a lockstep log has none: FLYING from
    its "released", then ENDED ("flight over: X") or ABORTED (the supervisor's words) at its
    last event."""
    out = []
    for t, text in events:
        m = _TRANSITION.match(text)
        if m:
            out.append(Transition(t, m.group(1), m.group(2), m.group(3) or ""))
    if out or not events:
        return tuple(out)
    released = [t for t, text in events if text == "released"]
    if not released:
        return ()
    out.append(Transition(released[0], "ARMED", "FLYING", ""))
    t_end, last = events[-1]
    if t_end > released[0] or last != "released":
        if last.startswith("flight over: "):
            out.append(Transition(t_end, "FLYING", "ENDED", last.removeprefix("flight over: ")))
        else:
            out.append(Transition(t_end, "FLYING", "ABORTED", last))
    return tuple(out)


def _flights(
    command: Series, events: Sequence[tuple[float, str]], transitions: Sequence[Transition]
) -> tuple[Flight, ...]:
    """Each release (a command's time less its t_flight_s) and when that flight was over: the
    first change of state out of FLYING after it, else its last command."""
    releases: list[list[float]] = []  # [release, last command]
    for t, t_flight in zip(command.t_s, command.values[:, 3], strict=True):
        if not math.isfinite(t_flight):
            continue
        release = float(t - t_flight)
        if releases and abs(release - releases[-1][0]) < 0.1:
            releases[-1][1] = float(t)
        else:
            releases.append([release, float(t)])
    flights = []
    for release, last in releases:
        leaving = [tr.t_s for tr in transitions if tr.before == "FLYING" and tr.t_s >= release]
        flights.append(Flight(release, min(leaving) if leaving else last))
    return tuple(flights)


def _with_wind(flight: Flight, estimate: Series, mocap: Series, truth: Series) -> Flight:
    """The flight with its wind track: each estimate in it, at the pose the station had then,
    with the true wind it had then (if any)."""
    t = estimate.t_s
    inside = np.flatnonzero((t >= flight.release_t_s) & (t <= flight.end_t_s))
    if not len(inside):
        return flight
    at, posed = _at(mocap, t[inside], POSE_STALE_S)
    where, known = _at(truth, t[inside], POSE_STALE_S)
    track = []
    for k, i in enumerate(inside):
        if not posed[k]:
            continue
        true = _three(truth.values[where[k], :3]) if known[k] and len(truth.t_s) else None
        track.append(
            (
                float(t[i]),
                WindSample(
                    _three(mocap.values[at[k], :3]), _three(estimate.values[i, 12:15]), true
                ),
            )
        )
    return replace(flight, wind_track=tuple(s for _, s in track),
                   wind_t_s=np.array([ts for ts, _ in track]))  # fmt: skip


def _plans(
    timed: dict[str, list[tuple[int, dict[str, Any]]]],
) -> tuple[np.ndarray, tuple[tuple[tuple[float, float, float], ...], ...]]:
    """The /foxglove/plan lines (NED) at log times: the MCAP log time less the median offset of
    the /mocap records' log times from their t_s."""
    mocap = [(ns, r["t_s"]) for ns, r in timed.get("/mocap", []) if r.get("t_s") is not None]
    rows = timed.get("/foxglove/plan", [])
    if not mocap or not rows:
        return np.zeros(0), ()
    offset_ns = float(np.median([ns - t * 1e9 for ns, t in mocap]))
    out: list[tuple[float, tuple[tuple[float, float, float], ...]]] = []
    for ns, update in rows:
        for entity in update.get("entities", []):
            if entity.get("id") == "plan" and entity.get("lines"):
                points = entity["lines"][0]["points"]
                path = tuple((float(q["x"]), float(q["y"]), float(q["z"])) for q in points)
                out.append(((ns - offset_ns) / 1e9, path))
    out.sort(key=lambda row: row[0])
    return np.array([t for t, _ in out]), tuple(path for _, path in out)


def _lateral_limit(arenas: Sequence[dict[str, Any]]) -> float | None:
    """The |y| of the walls the log drew (station/runtime/foxglove_scene.py)."""
    for update in arenas:
        for entity in update.get("entities", []):
            if entity.get("id") == "walls" and entity.get("cubes"):
                return abs(float(entity["cubes"][0]["pose"]["position"]["y"]))
    return None


def _at(series: Series, grid: np.ndarray, stale_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Each grid time's last record index and whether it is younger than `stale_s`."""
    i = series.indices(grid)
    ok = i >= 0
    if len(series.t_s):
        ok &= grid - series.t_s[np.maximum(i, 0)] < stale_s
    return np.maximum(i, 0), ok


def _column(series: Series, cols: slice | int, grid: np.ndarray, stale_s: float) -> np.ndarray:
    i, ok = _at(series, grid, stale_s)
    if not len(series.t_s):
        width = len(range(series.values.shape[1])[cols]) if isinstance(cols, slice) else 1
        return np.full((len(grid), width), np.nan)
    values = series.values[i][:, cols].reshape(len(grid), -1).copy()
    values[~ok] = np.nan
    return values


def tick_rows(rec: Recording) -> tuple[TickRow, ...]:
    """The plots' rows over the whole log, one every TICK_S (the module docstring)."""
    grid = rec.start_s + TICK_S * np.arange(int((rec.end_s - rec.start_s) / TICK_S + 1e-6) + 1)
    n = len(grid)
    pose = _column(rec.mocap, slice(0, 6), grid, POSE_STALE_S)
    flying = np.zeros(n, dtype=bool)
    for flight in rec.flights:
        flying |= (grid >= flight.release_t_s) & (grid <= flight.end_t_s)
    command = _column(rec.command, slice(0, 3), grid, SENT_NOW_S)
    applied = _column(rec.telemetry, slice(0, 3), grid, POSE_STALE_S)
    wind_hat = _column(rec.estimate, slice(12, 15), grid, POSE_STALE_S)
    solve = _column(rec.estimate, 15, grid, TICK_S)[:, 0]
    wind_true = _column(rec.truth, slice(0, 3), grid, POSE_STALE_S)
    nan = np.full((n, 1), np.nan)
    table = np.hstack([
        grid[:, None], pose[:, 1:2], pose[:, 5:6], -pose[:, 2:3], command, applied,
        nan, nan, nan, wind_hat, wind_true, solve[:, None], nan, nan, nan, nan,
    ])  # fmt: skip
    return tuple(TickRow(*row) for row in table.tolist())


class ReplayClock:
    """Log time that runs at `speed` while playing (see the module docstring)."""

    def __init__(
        self, start_s: float, end_s: float, *, speed: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:  # fmt: skip
        self.start_s, self.end_s = start_s, end_s
        self._clock = clock
        self._lock = threading.Lock()
        self._speed = _checked_speed(speed)
        self._at_s = start_s
        self._since: float | None = None
        """The monotonic time `_at_s` was taken, while playing (None: paused)."""

    @property
    def speed(self) -> float:
        return self._speed

    @property
    def playing(self) -> bool:
        with self._lock:
            self._settle()
            return self._since is not None

    def position(self) -> float:
        with self._lock:
            self._settle()
            return self._at_s

    def play(self) -> None:
        with self._lock:
            self._settle()
            if self._at_s >= self.end_s:
                self._at_s = self.start_s  # play at the end starts over
            if self._since is None:
                self._since = self._clock()

    def pause(self) -> None:
        with self._lock:
            self._settle()
            self._since = None

    def seek(self, t_s: float) -> None:
        with self._lock:
            self._settle()
            self._at_s = min(max(float(t_s), self.start_s), self.end_s)
            if self._since is not None:
                self._since = self._clock()

    def set_speed(self, speed: float) -> None:
        speed = _checked_speed(speed)
        with self._lock:
            self._settle()
            self._speed = speed

    def _settle(self) -> None:
        """Under the lock: advance `_at_s` to now; stop at the end."""
        if self._since is None:
            return
        now = self._clock()
        self._at_s = min(self._at_s + (now - self._since) * self._speed, self.end_s)
        self._since = None if self._at_s >= self.end_s else now


MAX_SPEED = 100.0


def _checked_speed(speed: float) -> float:
    if not (isinstance(speed, int | float) and 0 < speed <= MAX_SPEED):
        raise UserError(f"--speed {speed}: expected a number above 0, at most {MAX_SPEED:g}")
    return float(speed)


class LogReplay:
    """A recorded flight as the dashboard's station (see the module docstring)."""

    def __init__(
        self, recording: Recording, *, speed: float = 1.0, params: Any = None,
        clock: Callable[[], float] = time.monotonic, fans: tuple[DrawnFan, ...] | None = None,
    ) -> None:  # fmt: skip
        self.recording = recording
        self.fans = fans
        """The fans of the wind flown, when told (a log does not record its wind)."""
        self.params = params
        """The vehicle drawn (its arm places the moving mass), like a runtime's."""
        self.clock = ReplayClock(recording.start_s, recording.end_s, speed=speed, clock=clock)
        self.refused: Counter[str] = Counter()
        """Intents submitted (by kind): none is acted on."""
        self._cache: tuple[float, StationSnapshot] | None = None

    @property
    def path(self) -> str:
        return self.recording.path

    def submit(self, intent: Intent) -> None:
        self.refused[intent.kind.value] += 1

    def play(self) -> None:
        self.clock.play()

    def pause(self) -> None:
        self.clock.pause()

    def seek(self, t_s: float) -> None:
        self.clock.seek(t_s)

    def set_speed(self, speed: float) -> None:
        self.clock.set_speed(speed)

    def snapshot(self) -> StationSnapshot:
        t = self.clock.position()
        cached = self._cache
        if cached is not None and cached[0] == t:
            return cached[1]
        snap = self.snapshot_at(t)
        self._cache = (t, snap)
        return snap

    def snapshot_at(self, t_s: float) -> StationSnapshot:
        rec = self.recording
        t = min(max(float(t_s), rec.start_s), rec.end_s)
        state, abort_reason, end_reason = _state_at(rec.transitions, t)
        flight = _flight_at(rec.flights, t)
        i_pose = rec.mocap.index(t)
        pose = None if i_pose < 0 else tuple(float(v) for v in rec.mocap.values[i_pose])
        first = int(np.searchsorted(rec.mocap.t_s, t - TRAIL_S, side="right"))
        trail_pts = rec.mocap.values[first : i_pose + 1, :3]
        step = max(1, math.ceil(len(trail_pts) / TRAIL_POINTS))
        trail = tuple(tuple(float(v) for v in p) for p in trail_pts[::-step][::-1])
        i_est = rec.estimate.index(t)
        est = None if i_est < 0 else rec.estimate.values[i_est]
        i_cmd = rec.command.index(t)
        cmd = None if i_cmd < 0 else rec.command.values[i_cmd]
        phase = rec.command_phase[i_cmd] if i_cmd >= 0 and t - rec.command.t_s[i_cmd] < 0.5 else ""
        i_tel = rec.telemetry.index(t)
        tel = None if i_tel < 0 else rec.telemetry.values[i_tel]
        i_truth = rec.truth.index(t)
        truth = None
        if i_truth >= 0 and t - rec.truth.t_s[i_truth] < POSE_STALE_S:
            truth = rec.truth.values[i_truth]
        i_id = rec.identity.index(t)
        flying = state in ("ARMED", "FLYING")
        in_force = cmd is not None and flying and t - rec.command.t_s[i_cmd] < SENT_NOW_S
        ticks = _window(rec.ticks, rec.tick_t_s, t)
        events = [f"{te:7.2f} s  {text}" for te, text in rec.events if te <= t]
        solver: dict[str, Any] = {}
        if est is not None:
            solver = {"status": rec.estimate_status[i_est], "solve_time_ms": float(est[15])}
        return StationSnapshot(
            t_s=t,
            state=state,
            abort_reason=abort_reason,
            end_reason=end_reason,
            notice=NOTICE,
            controller="(recorded)",
            device_id=None if i_id < 0 else int(rec.identity.values[i_id][0]),
            boot_id=None if i_id < 0 else int(rec.identity.values[i_id][1]),
            device_state="" if tel is None else _name(DeviceState, tel[4]),
            watchdog="" if tel is None else _name(WatchdogState, tel[5]),
            pose_ned=pose,
            trail_ned_m=trail,  # type: ignore[arg-type]
            estimate_x=None if est is None else tuple(float(v) for v in est[:12]),
            wind_hat_ned_mps=None if est is None else _three(est[12:15]),
            wind_true_ned_mps=None if truth is None else _three(truth[:3]),
            truth_p_ned_m=None if truth is None else _three(truth[3:6]),
            command=None if cmd is None else _three(cmd[:3]),
            applied=None if tel is None else _three(tel[:3]),
            rates_hz=_rates(rec, t),
            solver={} if est is None else {"estimator": solver},
            events=tuple(events[-RECENT_EVENTS:]),
            battery_v=None if tel is None else round(float(tel[3]), 3),
            refusals={},
            trail_count=i_pose + 1,
            recent_ticks=ticks,
            plan_ned_m=self._plan_at(t) if state == "FLYING" and phase == "control" else (),
            phase=phase,
            flight_t_s=None if flight is None else min(t, flight.end_t_s) - flight.release_t_s,
            flight_over=flight is not None and t >= flight.end_t_s,
            command_in_force=bool(in_force),
            command_age_s=None if cmd is None else t - float(rec.command.t_s[i_cmd]),
            link_age_s=_age(rec.device, t),
            telemetry_age_s=_age(rec.telemetry, t),
            mocap_age_s=_age(rec.mocap, t),
            truth_age_s=_age(rec.truth, t),
            lateral_limit_m=rec.lateral_limit_m,
            wind_track=() if flight is None else _until(flight, t),
            fans=self.fans,
        )

    def _plan_at(self, t: float) -> tuple[tuple[float, float, float], ...]:
        rec = self.recording
        i = int(np.searchsorted(rec.plan_t_s, t, side="right")) - 1
        if i < 0 or t - rec.plan_t_s[i] >= PLAN_STALE_S:
            return ()
        return rec.plans[i]


def _until(flight: Flight, t: float) -> tuple[WindSample, ...]:
    return flight.wind_track[: int(np.searchsorted(flight.wind_t_s, t, side="right"))]


def _window(ticks: Sequence[TickRow], times: np.ndarray, t: float) -> tuple[TickRow, ...]:
    """The rows of the REFILL_S up to t: none after it."""
    last = int(np.searchsorted(times, t, side="right"))
    first = int(np.searchsorted(times, t - REFILL_S, side="right"))
    return tuple(ticks[first:last])


def _state_at(transitions: Sequence[Transition], t: float) -> tuple[str, str, str]:
    """(state, abort reason, end reason) at t from the changes of state before it."""
    if not transitions:
        return "RECORDED", "", ""
    state, abort_reason, end_reason = transitions[0].before, "", ""
    for tr in transitions:
        if tr.t_s > t:
            break
        state = tr.after
        if tr.after == "ABORTED":
            abort_reason = tr.reason
        elif tr.before == "ABORTED":
            abort_reason = ""
        if tr.after == "ENDED":
            end_reason = tr.reason
        elif tr.before == "ENDED":
            end_reason = ""
    return state, abort_reason, end_reason


def _flight_at(flights: Sequence[Flight], t: float) -> Flight | None:
    """The flight in progress at t, or the last one before it."""
    out = None
    for flight in flights:
        if flight.release_t_s <= t:
            out = flight
    return out


def _rates(rec: Recording, t: float) -> dict[str, float]:
    """Records a second over the last second, as the station's rate windows."""
    out = {}
    for name, series in (("telemetry", rec.telemetry), ("mocap", rec.mocap)):
        a = np.searchsorted(series.t_s, t - 1.0, side="right")
        b = np.searchsorted(series.t_s, t, side="right")
        out[name] = float(b - a)
    return out


def _age(series: Series, t: float) -> float | None:
    i = series.index(t)
    return None if i < 0 else max(0.0, t - float(series.t_s[i]))


def _three(values: Any) -> tuple[float, float, float]:
    a, b, c = (float(v) for v in values)
    return (a, b, c)


def _name(kind: type[DeviceState] | type[WatchdogState], value: float) -> str:
    try:
        return kind(int(value)).name
    except ValueError:
        return str(int(value))
