"""The real-time shell: the station's estimator and controller flying a device on the wall clock.

DESIGN.md example 1's second shell (station/simulation/lockstep.py is the first): the same Estimator
and Controller objects (station/flight/catalogue.py), here driven by a 40 Hz control tick on the
monotonic clock.

Threads (every one named):
    * "station-loop" (this module): everything below. Per tick it drains the device link
      (decoding in DeviceSession, acks, reboots), the mocap stream and the ground-truth link
      (station/runtime/pose_sources.py),
      applies queued operator intents, updates readiness and the flight state machine
      (station/runtime/flight_state.py), runs the flight core (estimator -> controller -> safety
      supervisor) -> Setpoint while ARMED or FLYING, sends the 10 Hz heartbeat (once the device's
      state is known, and never for a vehicle armed under another session: the state machine
      says when it `vouches`), writes every sample to the flight log
      (station/runtime/flight_log.py) and publishes a new snapshot (station/runtime/snapshot.py).
    * the links' receive threads: only enqueue datagrams (comms).
    * "station-build": sets up a newly chosen controller pair (solver build) off the loop.
    * callers (dashboard, CLI, tests): `submit(intent)` and `snapshot()` only.

The flight is the core's (paper §V): the take-off thrust while ARMED; from the tick the device
reports RELEASED the estimator runs, the take-off thrust is held for `takeoff_s` (none with
`takeoff_mode` "controlled"), then the controller commands through the supervisor; the core ends the
flight (arena end, floor, `max_flight_s`: Disarm sent) or aborts it (|y| ≥ 2 m, altitude band, mocap
or device link lost: Abort sent, latched by the state machine).
"""

from __future__ import annotations

import math
import os
import queue
import re
import threading
import time
from collections import Counter, deque
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from firmware_protocol.messages import (
    Abort,
    Arm,
    Disarm,
    Heartbeat,
    Identity,
    Release,
    ResetAbort,
    Setpoint,
    Telemetry,
)
from firmware_protocol.state import P_NED, POSE
from station.common.lifecycle import SolveStats, StateEstimate, WindField
from station.common.percentiles import summary
from station.flight.catalogue import make_pair
from station.flight.core import FlightCore, FlightRules, TickInput, TickOutput
from station.flight.counters import station_counters
from station.flight.safety import SafetyLimits
from station.params.arena import Arena, TakeoffMode, paper_arena
from station.params.vehicle import VehicleParams, arm_command_si, arm_command_wire
from station.runtime.device_session import CommandOutcome, DeviceSession
from station.runtime.flight_log import FlightLog, channel_schemas
from station.runtime.flight_state import (
    FlightState,
    FlightStateMachine,
    Intent,
    IntentKind,
    RateWindow,
)
from station.runtime.foxglove_live import FoxgloveLive
from station.runtime.pose_sources import PoseSources, with_mocap_band
from station.runtime.priority import use_realtime_priority
from station.runtime.readiness import ReadinessRules, VehicleCheck
from station.runtime.snapshot import (
    RECENT_TICKS,
    DrawnFan,
    SnapshotBox,
    StationSnapshot,
    tick_row,
)

RECENT_EVENTS = 50
"""Events kept for the dashboard's event list (state changes, refusals, Nacks, vetoes)."""
AUTO_TRIES = 3
"""`auto_fly` arms (and releases) at most this often when an Arm or Release fails."""
LEAVE_S = 1.0
"""How long a stopping station waits for the answer to its last Abort or Disarm."""


@dataclass(frozen=True)
class StationConfig:
    device_uri: str
    mocap_uri: str
    key: bytes | None = field(repr=False)
    """The protocol key (kept out of the repr: a config in a message or log never shows it)."""
    truth_uri: str | None = None
    controller: str = "pid"
    log_path: str | None = None
    control_period_s: float = 0.025
    heartbeat_period_s: float = 0.1
    takeoff_s: float = field(default_factory=lambda: paper_arena().release.takeoff_s)
    takeoff_thrust_gf: float = field(
        default_factory=lambda: paper_arena().release.takeoff_thrust_gf
    )
    takeoff_mode: TakeoffMode = field(default_factory=lambda: paper_arena().release.takeoff_mode)
    """"hold" (the paper's) or "controlled" (station/params/arena.py, `Release.takeoff_mode`)."""
    setpoint_valid_ms: int = 100
    max_flight_s: float | None = None
    auto_fly: bool = False
    """Arm as soon as READY and release as soon as ARMED (`rgblimp fly` without --manual)."""
    limits: SafetyLimits = field(default_factory=SafetyLimits)
    arena: Arena = field(default_factory=paper_arena)
    """What the flight log draws for Foxglove (the limits above are the ones flown)."""
    fans: tuple[DrawnFan, ...] | None = None
    """The fans of the wind flown, for the dashboard (the simulation knows them: the snapshot's
    `fans`); None: not known (a real vehicle)."""
    readiness: ReadinessRules | None = None
    """The vehicle's readiness (station/runtime/readiness.py): release pose and tolerances,
    battery threshold; None: the paper arena's and this vehicle file's."""
    foxglove_port: int | None = None
    """Serve the live flight to Foxglove on this port (station/runtime/foxglove_live.py; 0: any
    free port), else None."""
    foxglove_host: str = "127.0.0.1"
    rt_priority: int | None = None
    """SCHED_FIFO priority for the station's threads (station/runtime/priority.py), taken by
    `start` for the calling thread and every thread started after it; None: as the OS gives."""
    wind_map: WindField | None = field(default=None, repr=False)
    """The arena's wind map (`--wind-map`), for the controllers that predict with one
    (`mhe-mpc-map`; the others ignore it) and the dashboard's arrows."""


@dataclass(frozen=True)
class FlightSample:
    """One control tick of a released flight, for the flight's report and metrics."""

    t_s: float
    """Since the release."""
    x: np.ndarray
    """(12,) SI, NED: pose as measured by mocap, rates and velocities as estimated."""
    u: np.ndarray
    controlled: bool


def problem_kind(text: str) -> str:
    """A mocap problem without its figures (a stall's duration grows while it lasts)."""
    return re.sub(r"[0-9.]+ s\b", "", text).strip()


class StationRuntime:
    """See the module docstring. `start()`, then `submit`/`snapshot` from any thread, `stop()`."""

    def __init__(self, config: StationConfig, params: VehicleParams) -> None:
        self.config = config
        self.params = params
        readiness = config.readiness or ReadinessRules.of(paper_arena(), params.battery)
        self.machine = FlightStateMachine(rules=readiness)
        self.machine.mode = config.controller
        rules = FlightRules(
            takeoff_s=config.takeoff_s,
            takeoff_thrust_gf=config.takeoff_thrust_gf,
            takeoff_mode=config.takeoff_mode,
            max_flight_s=config.max_flight_s,
        )
        pair = make_pair(config.controller, params, wind_map=config.wind_map)
        self.core = FlightCore(params, *pair, config.limits, rules)
        self._box = SnapshotBox()
        self._intents: queue.SimpleQueue[Intent] = queue.SimpleQueue()
        self._stop = threading.Event()
        self._urgent = threading.Event()
        """Set by `submit(ABORT)` (and `stop`): the loop applies the queued intents at once
        instead of at its next tick (up to a period later)."""
        self.finished = threading.Event()
        """Set when a released flight has ended or been aborted, or the loop has stopped."""
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None
        self.session: DeviceSession | None = None
        self.sources: PoseSources | None = None
        self.log: FlightLog | None = None
        self.live: FoxgloveLive | None = None
        """The live Foxglove server (`foxglove_port`), else None."""
        self._building: tuple[str, threading.Thread, list] | None = None
        self.counters: Counter[str] = Counter()
        self.jitter_ms: deque[float] = deque(maxlen=20_000)
        self.track: list[FlightSample] = []
        """The samples of the last released flight (a new list at each release)."""
        self.flights: list[list[FlightSample]] = []
        """Every released flight's samples, in order (the last is `track`)."""
        self.flight_ends: list[str] = []
        """How each of `flights` ended (the core's code, "aborted" for an operator's abort;
        "" while it flies or when the station stopped it)."""
        self.exit_reason = ""
        self.loop_cpu_s = 0.0
        self.loop_wall_s = 0.0
        self.process_cpu_s = 0.0
        self._t0 = time.monotonic()
        self._recent: deque[str] = deque(maxlen=RECENT_EVENTS)
        self._ticks: deque = deque(maxlen=RECENT_TICKS)
        self._notes: queue.SimpleQueue[tuple[str, str | None]] = queue.SimpleQueue()

    # -- public ----------------------------------------------------------------------------------
    @property
    def pair(self) -> tuple[Any, Any]:
        """The estimator and controller in force."""
        return self.core.estimator, self.core.controller

    def start(self) -> None:
        """Set up the controller pair and open every link (errors raise here), start the loop."""
        for part in self.pair:
            part.setup()
        c = self.config
        if c.rt_priority is not None:  # after the solvers' compilers ran; before any thread
            use_realtime_priority(c.rt_priority)
        try:
            self.session = DeviceSession(c.device_uri, c.key)
            self.sources = PoseSources(c.mocap_uri, c.truth_uri, self._write)
            # Readiness judges the mocap rate against what this source streams (Motive: 120+ Hz).
            m = self.machine
            m.bands = with_mocap_band(m.bands, self.sources.mocap_rate_hz)
            if c.foxglove_port is not None:
                self.live = FoxgloveLive(c.foxglove_port, channel_schemas(), c.foxglove_host)
            sink = None if self.live is None else self.live.publish
            if c.log_path or sink is not None:  # Foxglove alone: the same records, no file kept
                path = c.log_path or os.devnull
                self.log = FlightLog(path, arena=c.arena, sink=sink)
            if self.session.notice:
                self._event(self.session.notice)
        except BaseException:
            self._close_all()
            raise
        self._thread = threading.Thread(target=self._run, name="station-loop", daemon=True)
        self._thread.start()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def submit(self, intent: Intent) -> None:
        """Queue an operator intent (any thread; applied on the loop's next tick, an Abort at
        once: the loop wakes for it)."""
        self._intents.put(intent)
        if intent.kind is IntentKind.ABORT:
            self._urgent.set()

    def snapshot(self) -> StationSnapshot:
        return self._box.get()

    def note(self, text: str, count: str | None = None) -> None:
        """An event from outside the loop (any thread: the dashboard's process died): put in
        the events and the log by the loop at its next tick, and `count` (a station counter)
        counted."""
        self._notes.put((text, count))

    def stop(self, timeout: float = 5.0) -> None:
        self._stop.set()
        self._urgent.set()
        if self._thread is not None:
            self._thread.join(timeout)
        self._close_all()

    def tick_stats(self) -> dict[str, float]:
        """Tick lateness percentiles (ms); CPU % of one core of the loop thread and of the whole
        station process (dashboard included when it runs in the process)."""
        late = summary(self.jitter_ms, (0.5, 0.99))
        wall = self.loop_wall_s or math.nan
        return {
            "ticks": late["n"],
            "late_p50_ms": late["p50"],
            "late_p99_ms": late["p99"],
            "late_max_ms": late["max"],
            "overruns": self.counters["tick overruns"],
            "loop_cpu_percent": 100 * self.loop_cpu_s / wall,
            "process_cpu_percent": 100 * self.process_cpu_s / wall,
        }

    # -- the loop --------------------------------------------------------------------------------
    @property
    def _session(self) -> DeviceSession:
        """The device session, for the loop (which `start` starts only once it is open)."""
        if self.session is None:
            raise RuntimeError("the station loop runs only after start() opened the device link")
        return self.session

    @property
    def _sources(self) -> PoseSources:
        """The pose sources, for the loop (which `start` starts only once they are open)."""
        if self.sources is None:
            raise RuntimeError("the station loop runs only after start() opened the mocap link")
        return self.sources

    def _run(self) -> None:
        try:
            self._loop()
        except BaseException as exc:  # recorded and shown; the finally below makes it safe
            self.error = exc
            self._event(f"station loop crashed: {type(exc).__name__}: {exc}")
        finally:
            self._leave()
            self.finished.set()

    def _loop(self) -> None:
        c = self.config
        self._t0 = time.monotonic()
        cpu0, process0 = time.thread_time(), time.process_time()
        self._input = self._sources.input
        self._rates = {n: RateWindow() for n in ("device heartbeat", "telemetry")}
        self._rates["mocap"] = self._sources.rate
        self._telemetry: Telemetry | None = None
        self._estimate: StateEstimate | None = None
        self._command: np.ndarray | None = None
        self._released_at: float | None = None
        self._notice = ""
        self._solver: dict[str, Any] = {}
        self._link_dict: dict[str, Any] = {}
        self._events_seen = 0
        self._auto_armed = False
        self._auto_tries = 0
        self._vouched = False
        self._log_cut_said = False
        self._mocap_problems: set[str] = set()
        self._last_abort_send = -math.inf
        self._last_rates: dict[str, float] = {}
        # For the snapshot (the dashboard's plots, plan, timer and instruments).
        self._telemetry_at: float | None = None
        self._command_at: float | None = None
        self._sent_now = False
        self._solve_ms = math.nan
        self._plan: tuple[tuple[float, float, float], ...] = ()
        self._phase = ""
        self._veto = ""
        self._flight_start: float | None = None
        self._flight_end: float | None = None
        next_tick = next_heartbeat = time.monotonic()
        while not self._stop.is_set():
            delay = next_tick - time.monotonic()
            if delay > 0 and self._urgent.wait(delay):
                self._urgent.clear()
                if self._stop.is_set():
                    break
                self._apply_now(time.monotonic())
                continue
            if self._stop.is_set():
                break
            now = time.monotonic()
            self.jitter_ms.append((now - next_tick) * 1000)
            next_tick += c.control_period_s
            if now > next_tick:  # a whole period late: skip the missed ticks, count them
                self.counters["tick overruns"] += 1
                next_tick = now + c.control_period_s
            if now >= next_heartbeat:
                self._heartbeat(now, due=True)
                next_heartbeat += c.heartbeat_period_s
                if now > next_heartbeat:
                    next_heartbeat = now + c.heartbeat_period_s
            self._tick(now)
            self._heartbeat(now, due=False)
            self.loop_cpu_s = time.thread_time() - cpu0
            self.process_cpu_s = time.process_time() - process0
            self.loop_wall_s = time.monotonic() - self._t0

    def _tick(self, now: float) -> None:
        t = now - self._t0
        self._sent_now, self._solve_ms = False, math.nan
        self._receive_device(now, t)
        pose = self._sources.read_mocap(t)
        self._sources.read_truth(t)
        self._check_build()
        self._drain_intents(now, t)
        link_age = math.inf if self._session.last_rx_s is None else now - self._session.last_rx_s
        rates = {name: w.rate_hz(now) for name, w in self._rates.items()}
        self._last_rates = rates
        tel, p = self._telemetry, self._input.pose_ned
        vehicle = VehicleCheck(
            None if p is None else tuple(float(v) for v in p),
            self._input.age_s(now),
            None if tel is None else tel.battery_v,
        )
        self.machine.on_rates(rates, link_age, t, holds=self._holds(now), vehicle=vehicle)
        self._fly(now, t, pose is not None, link_age)
        if self.machine.state is FlightState.ABORTED:
            self._keep_device_aborted(now)
        for outcome in self._session.retry(now):
            self._notice = outcome.detail
            self._event(outcome.detail)
            self._note_outcome(outcome, now, t)
        self._publish(now, t, rates)
        if self.log is not None:
            self.log.flush_if_due()
            if self.log.failure is not None and not self._log_cut_said:
                self._log_cut_said = True
                self._refuse(
                    f"the flight log {self.log.path} cannot be written ({self.log.failure}):"
                    " the flight goes on without it, its records counted as log write failures"
                )

    def _apply_now(self, now: float) -> None:
        """Between ticks, for an Abort: the queued intents applied, the state published."""
        t = now - self._t0
        self._drain_intents(now, t)
        self._publish(now, t, self._last_rates, tick=False)

    def _drain_intents(self, now: float, t: float) -> None:
        while True:
            try:
                intent = self._intents.get_nowait()
            except queue.Empty:
                break
            self._apply(intent, now, t)

    def _holds(self, now: float) -> tuple[str, ...]:
        """What keeps the station from READY besides the rates: the mocap source's problems (a
        stalled stream, a missing body; each said once in the events when it starts), a flight
        log that was cut."""
        problems = self._sources.problems(now)
        for problem in problems:
            # Said again only once it has cleared: the stall's duration in the text changes.
            if problem_kind(problem) not in self._mocap_problems:
                self._event(problem)
        kinds = {problem_kind(p) for p in problems}
        for kind in sorted(self._mocap_problems - kinds):
            self._event(f"cleared: {kind}")
        self._mocap_problems = kinds
        log = self.log
        if log is None or log.failure is None:
            return tuple(problems)
        return (
            *problems,
            f"the flight log {log.path} cannot be written ({log.failure}): no flight without"
            " the log asked for; restart the station with a log it can write",
        )

    def _heartbeat(self, now: float, due: bool) -> None:
        """The 10 Hz Heartbeat (`due`), only while the state machine `vouches` for the vehicle
        (flight_state.py: never for one armed under another session); sent at once when it
        starts to, so the device has heard one before this station's first Arm."""
        vouches = self.machine.vouches
        if vouches and (due or not self._vouched):
            self._session.heartbeat(now)
        self._vouched = vouches

    # -- inputs ----------------------------------------------------------------------------------
    def _receive_device(self, now: float, t: float) -> None:
        frames, outcomes = self._session.receive(now)
        for frame in frames:
            m = frame.message
            if isinstance(m, Telemetry):
                self._rates["telemetry"].add(now)
                self._telemetry, self._telemetry_at = m, now
                self.machine.on_device_state(m.state, t)
            elif isinstance(m, Heartbeat):
                self._rates["device heartbeat"].add(now)
            elif isinstance(m, Identity):
                self.machine.on_identity(m.boot_id, t)
            if self.log is not None:
                self._write("/telemetry", {"t_s": t, "type": type(m).__name__, **asdict(m)})
        for outcome in outcomes:
            if not outcome.accepted:
                self._notice = outcome.detail
            self._event(outcome.detail)
            self._note_outcome(outcome, now, t)

    def _note_outcome(self, outcome: CommandOutcome, now: float, t: float) -> None:
        """A command's end: an Arm or Release left unanswered is followed by Disarm (it may have
        arrived: flight_state.py); a refused Arm is forgotten. Either way --auto tries the
        arming again, up to AUTO_TRIES times."""
        if outcome.accepted or outcome.name not in ("Arm", "Release"):
            return
        m = self.machine
        if not outcome.answered:
            if m.command_unanswered(outcome.name, t):
                self._session.command(Disarm(), now)
        elif outcome.name == "Arm":
            m.arm_failed(t)
        if self.config.auto_fly and self._auto_armed and m.state is not FlightState.FLYING:
            self._auto_tries += 1
            if self._auto_tries < AUTO_TRIES:
                self._auto_armed, self._released_at = False, None  # arm again once READY
            else:
                self._refuse(f"--auto: gave up after {AUTO_TRIES} tries to arm and release")
                self.exit_reason = "not-released"
                self.finished.set()

    # -- intents and the flight ------------------------------------------------------------------
    def _apply(self, intent: Intent, now: float, t: float) -> None:
        if intent.kind is IntentKind.ARM and self._building is not None:
            self._refuse(f"arm refused: controller {self._building[0]} is still being set up")
            return
        decision = self.machine.apply_intent(intent, t)
        if not decision.accepted:
            self._notice = decision.reason
            return
        kind = intent.kind
        if kind is IntentKind.ARM:
            self._session.command(Arm(), now)
        elif kind is IntentKind.RELEASE:
            self._session.command(Release(), now)
        elif kind is IntentKind.ABORT:
            self._session.command(Abort(), now)
            self._last_abort_send = now
            self._flight_over("aborted")
        elif kind is IntentKind.RESET_ABORT:
            self._session.cancel(Abort)
            self._session.command(ResetAbort(), now)
            self._released_at = None
            self.finished.clear()
        elif kind is IntentKind.MODE and intent.value != self.config.controller:
            self._start_build(intent.value)

    def _refuse(self, reason: str) -> None:
        self._notice = reason
        self._event(reason)

    def _start_build(self, name: str) -> None:
        result: list = []

        def build() -> None:
            try:
                estimator, controller = make_pair(name, self.params, self.config.wind_map)
                estimator.setup()
                controller.setup()
                result.append((estimator, controller))
            except Exception as exc:  # shown to the operator; the old pair stays in force
                result.append(exc)

        thread = threading.Thread(target=build, name="station-build", daemon=True)
        self._building = (name, thread, result)
        thread.start()

    def _check_build(self) -> None:
        if self._building is None or self._building[1].is_alive():
            return
        name, _, result = self._building
        self._building = None
        if result and not isinstance(result[0], BaseException):
            self.core.use(*result[0])
            self.config = replace(self.config, controller=name)
            self._event(f"controller {name} in force")
        else:
            self._refuse(f"controller {name} could not be set up: {result[:1]}")

    def _fly(self, now: float, t: float, pose_is_new: bool, link_age: float) -> None:
        c, m = self.config, self.machine
        if c.auto_fly and m.state is FlightState.READY and not self._auto_armed:
            self._auto_armed = True
            self.submit(Intent(IntentKind.ARM))
        state = m.state
        if (
            state is FlightState.ARMED
            and c.auto_fly
            and self._released_at is None
            and not self._session.has_pending(Release)
        ):
            self.submit(Intent(IntentKind.RELEASE))
            self._released_at = -1.0  # asked; the device's RELEASED starts the clock
        if state not in (FlightState.ARMED, FlightState.FLYING):
            return
        released = state is FlightState.FLYING
        t_s = 0.0
        if released:
            if self._released_at is None or self._released_at < 0:
                self._released_at = now
                self._flight_start, self._flight_end = now, None
                self._phase = ""
                self.core.release()
                # A new flight: its own samples, never mixed with an earlier flight's.
                self.track = []
                self.flights.append(self.track)
                self.flight_ends.append("")
            t_s = now - self._released_at
        tel = self._telemetry
        out = self.core.step(
            TickInput(
                released=released,
                clock_s=now,
                t_s=t_s,
                pose_ned=self._input.pose_ned,
                pose_is_new=pose_is_new,
                pose_age_s=self._input.age_s(now),
                link_age_s=link_age,
                reported_si=(
                    None
                    if tel is None
                    else arm_command_si(tel.thrust_gf, tel.delta_x_mm, tel.delta_y_mm)
                ),
            )
        )
        self._follow(out, now, t)

    def _follow(self, out: TickOutput, now: float, t: float) -> None:
        """Do what the core decided: send its command, or end or abort the flight."""
        for text in out.events:
            self._recent.append(f"{t:7.2f} s  {text}")
        released_at = self._released_at  # None before the release, -1 while it is asked for
        t_flight = now - released_at if released_at is not None and released_at >= 0 else None
        if self.log is not None:
            self.log.write_tick(t, out, t_flight)
        self._phase = out.phase
        solve_ms = 0.0
        if out.estimate is not None:
            self._estimate = out.estimate
            self._note_solve("estimator", out.estimate.stats)
            solve_ms += out.estimate.stats.solve_time_ms
        if out.control is not None:
            self._note_solve("controller", out.control.stats)
            solve_ms += out.control.stats.solve_time_ms
            self._plan = self._plan_in_force(out)
        else:
            self._plan = ()
        if out.estimate is not None or out.control is not None:
            self._solve_ms = solve_ms
        veto = problem_kind(out.veto)  # said once per run of the same kind of veto
        if veto and veto != self._veto:
            self._event(f"veto: {out.veto}")
        self._veto = veto
        p, est = self._input.pose_ned, out.estimate or self._estimate
        if t_flight is not None and p is not None and est is not None:
            x = np.array(est.x, dtype=float)
            x[POSE] = p  # positions and angles as measured, rates as estimated
            u = self._command if out.u is None else out.u  # the flight's end sends nothing new
            # As in the lockstep result: the tick that ends the flight counts as controlled
            # once the controller has taken over.
            controlled = out.controlled or (out.over and t_flight >= self.core.rules.hold_s)
            self.track.append(FlightSample(t_flight, x, np.array(u, dtype=float), controlled))
        if out.phase in ("aborted", "ended"):
            self._flight_over(out.code if out.phase == "aborted" else out.end)
        if out.phase == "aborted":
            self.exit_reason = out.code
            self.machine.abort(out.abort, t)
            self._session.command(Abort(), now)
            self._last_abort_send = now
            return
        if out.phase == "ended":
            self.exit_reason = out.end
            self.machine.end_flight(out.end, t)
            self._session.command(Disarm(), now)
            return
        if out.u is not None:  # only an ended or aborted flight has no command
            self._send_setpoint(out.u)

    def _flight_over(self, how: str) -> None:
        """The released flight in progress, if any, ended so."""
        if self.flight_ends and not self.flight_ends[-1] and self._released_at is not None:
            self.flight_ends[-1] = how

    def _plan_in_force(self, out: TickOutput) -> tuple[tuple[float, float, float], ...]:
        """The controller's predicted positions; after a failed solve the MPC flies on the last
        good plan's inputs (station/control/mpc.py), so that plan, one step shorter a tick."""
        predicted = None if out.control is None else out.control.predicted_x
        if predicted is not None:
            return tuple((float(x), float(y), float(z)) for x, y, z in predicted[:, P_NED])
        return self._plan[1:] if len(self._plan) > 2 else ()

    def _send_setpoint(self, u: np.ndarray) -> None:
        thrust_gf, dx_mm, dy_mm = arm_command_wire(u)
        self._session.send_setpoint(
            Setpoint(thrust_gf, dx_mm, dy_mm, valid_for_ms=self.config.setpoint_valid_ms)
        )
        self._command = u
        self._command_at, self._sent_now = time.monotonic(), True
        self.counters["setpoints sent"] += 1

    def _note_solve(self, which: str, stats: SolveStats) -> None:
        self._solver[which] = {
            "status": stats.status,
            "solve_time_ms": round(stats.solve_time_ms, 3),
            "iterations": stats.iterations,
        }

    def _keep_device_aborted(self, now: float) -> None:
        """Until the device itself reports ABORTED, keep telling it (the latch is the station's)."""
        tel = self._telemetry
        device_aborted = tel is not None and tel.state.name == "ABORTED"
        resend_due = now - self._last_abort_send >= 0.5 and not self.machine.reset_pending
        if not device_aborted and resend_due and not self._session.has_pending(Abort):
            self._session.command(Abort(), now)
            self._last_abort_send = now
        self.finished.set()

    # -- output ----------------------------------------------------------------------------------
    def _event(self, text: str) -> None:
        t = time.monotonic() - self._t0
        self._recent.append(f"{t:7.2f} s  {text}")
        self._write("/events", {"t_s": t, "text": text})

    def _write(self, topic: str, record: dict[str, Any]) -> None:
        if self.log is not None:
            self.log.write(topic, record)

    def _publish(self, now: float, t: float, rates: dict[str, float], tick: bool = True) -> None:
        m = self.machine
        while not self._notes.empty():
            text, count = self._notes.get_nowait()
            self._event(text)
            if count is not None:
                self.counters[count] += 1
        for t_event, text in m.events[self._events_seen :]:
            self._recent.append(f"{t_event:7.2f} s  {text}")
            self._write("/events", {"t_s": t_event, "text": text})
        self._events_seen = len(m.events)
        if m.state is FlightState.ENDED:
            self.finished.set()
        if tick:
            if self.counters["ticks"] % 4 == 0:
                self._link_dict = self._session.link.stats.snapshot().to_dict()
            self.counters["ticks"] += 1
        tel, est, identity = self._telemetry, self._estimate, self._session.identity
        pose, truth, sources = self._input.pose_ned, self._sources.truth_state, self._sources
        applied = None if tel is None else (tel.thrust_gf, tel.delta_x_mm, tel.delta_y_mm)
        flying = m.state in (FlightState.ARMED, FlightState.FLYING)
        in_force = self._sent_now and flying
        over = m.state is not FlightState.FLYING or self._phase in ("ended", "aborted")
        if self._flight_start is not None and self._flight_end is None and over:
            self._flight_end = now
        model = self.core.actuators.state
        self._ticks.append(
            tick_row(
                t,
                pose_ned=pose,
                command=None
                if self._command is None or not in_force
                else arm_command_wire(self._command),
                applied=applied,
                model=None if model is None or not flying else arm_command_wire(model),
                wind_hat_ned_mps=None if est is None else est.wind_ned_mps,
                wind_true_ned_mps=None if truth is None else truth["wind_ned_mps"],
                solve_ms=self._solve_ms,
                late_ms=self.jitter_ms[-1] if self.jitter_ms else math.nan,
                link=self._link_dict,
            )
        )
        counters = station_counters(
            self.core,
            {
                **self.counters,
                **self._sources.counters(),
                "log write failures": self.log.failures if self.log else 0,
            },
            rejected=self._session.refused,
            nacks=self._session.nacks,
            log_records=self.log.counts if self.log else None,
        )
        self._box.set(
            StationSnapshot(
                t_s=t,
                state=m.state.value,
                readiness_reasons=tuple(m.reasons),
                abort_reason=m.abort_reason,
                end_reason=m.end_reason,
                notice=self._notice,
                controller=self.config.controller,
                device_id=None if identity is None else identity.device_id,
                boot_id=m.boot_id,
                device_state="" if tel is None else tel.state.name,
                watchdog="" if tel is None else tel.watchdog.name,
                pose_ned=None if pose is None else tuple(float(v) for v in pose),
                trail_ned_m=tuple(self._sources.trail),
                estimate_x=None if est is None else tuple(float(v) for v in est.x),
                wind_hat_ned_mps=None if est is None else tuple(est.wind_ned_mps.tolist()),
                wind_true_ned_mps=None if truth is None else truth["wind_ned_mps"],
                truth_p_ned_m=None if truth is None else truth["p_ned_m"],
                command=None if self._command is None else arm_command_wire(self._command),
                applied=applied,
                rates_hz={k: round(v, 1) for k, v in rates.items()},
                link=self._link_dict,
                counters=counters,
                solver=dict(self._solver),
                events=tuple(self._recent),
                battery_v=None if tel is None else round(tel.battery_v, 3),
                refusals=self._refusals(),
                trail_count=sources.trail_count,
                recent_ticks=tuple(self._ticks),
                plan_ned_m=self._plan if flying and self._phase == "control" else (),
                phase=self._phase,
                flight_t_s=self._flight_time(now),
                flight_over=self._flight_end is not None,
                command_in_force=in_force,
                command_age_s=None if self._command_at is None else now - self._command_at,
                link_age_s=_age(now, self._session.last_rx_s),
                telemetry_age_s=_age(now, self._telemetry_at),
                mocap_age_s=_finite(self._input.age_s(now)),
                truth_age_s=_age(t, sources.truth_t_s),
                lateral_limit_m=self.config.limits.lateral_limit_m,
                fans=self.config.fans,
            )
        )

    def _refusals(self) -> dict[str, str]:
        """Why each operator intent would be refused now ("" when it would be accepted): the
        state machine's rules, and the loop's own (an Arm while a controller is being set up)."""
        out = {kind.value: self.machine.refusal(kind) for kind in IntentKind}
        if self._building is not None and not out[IntentKind.ARM.value]:
            out[IntentKind.ARM.value] = (
                f"arm refused: controller {self._building[0]} is still being set up"
            )
        return out

    def _flight_time(self, now: float) -> float | None:
        """Seconds since the release, stopped at the flight's end; None before any release."""
        if self._flight_start is None:
            return None
        return (self._flight_end or now) - self._flight_start

    # -- shutdown --------------------------------------------------------------------------------
    def _leave(self) -> None:
        """Leave the device safe: abort a flight in progress, disarm an armed device, and wait
        (at most LEAVE_S) for the answer to that or to a Disarm or Abort still being retried (a
        lossy link: the flight's end just sent one, and a 300 ms burst may eat it)."""
        session = self.session
        if session is None:
            return
        state, now = self.machine.state, time.monotonic()
        try:
            if state is FlightState.FLYING:
                session.command(Abort(), now)
                self._event("station stopping during the flight: Abort sent")
            elif state is FlightState.ARMED:
                session.command(Disarm(), now)
                self._event("station stopping while armed: Disarm sent")
            self._settle(session, now + LEAVE_S)
        except Exception as exc:  # the link may be gone; the device's watchdog disarms it
            self._event(f"could not tell the device on stopping: {exc}")
        snap = self._box.get()
        self._box.set(StationSnapshot(**{**snap.__dict__, "running": False}))

    def _settle(self, session: DeviceSession, deadline: float) -> None:
        """Retry a pending Abort or Disarm until answered or the deadline passes (a device
        never heard is not waited for); outcomes go to the events."""
        while session.has_pending(Abort) or session.has_pending(Disarm):
            now = time.monotonic()
            if now >= deadline or session.last_rx_s is None:
                self._event("stopping without the device's answer to the last Abort or Disarm")
                return
            _, outcomes = session.receive(now)
            outcomes += session.retry(now)
            for outcome in outcomes:
                self._event(f"on stopping: {outcome.detail}")
            time.sleep(0.01)

    def _close_all(self) -> None:
        for part in (self.session, self.sources):
            if part is not None:
                part.close()
        if self.log is not None:
            self.log.close()
        if self.live is not None:
            self.live.stop()
            self.live = None


def _age(now: float, then: float | None) -> float | None:
    return None if then is None else max(0.0, now - then)


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None
