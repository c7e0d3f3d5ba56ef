"""The flight core: one tick of the station's decision, the same in every shell.

    core = FlightCore(params, estimator, controller, limits, rules)
    core.release()                       # the vehicle left the releaser: a new flight
    out = core.step(TickInput(...))      # each control tick; out.u is the command to send

DESIGN.md example 1: the real-time runtime (station/runtime/loop.py: sockets, wall clock) and the
lockstep runner (station/simulation/lockstep.py: the plant, simulated time) both call this object
each tick, so a flight tuned in simulation is the flight the station flies. Nothing here reads a
clock, opens a socket or starts a thread: times and measurements come in, a command goes out.

What one tick does (paper §V):
- Before the release (`released=False`, the device ARMED in the releaser): the safety checks,
  then the take-off thrust, so the propeller is spinning when the vehicle is let go.
- After it: the safety checks (abort: |y| at the lateral limit, altitude out of its band, mocap or
  device link lost; end: the arena's end, the floor, the time limit), then the estimator every tick,
  from the first, with the newest pose (NaN on a tick without a new one: a dropout) and what acted
  since the last tick: the device reports its output, and the propeller and the winches lag it, so
  the actuator model (station/estimation/actuators.py, the vehicle's [actuators] lags) gives the
  mean actuator state over the interval. The take-off thrust is held for `takeoff_s` (the "hold"
  take-off, the paper's; a "controlled" take-off holds nothing: `FlightRules.hold_s`), then the
  controller's proposal goes through the safety supervisor (veto, clamp; a veto on its first tick
  holds the take-off command); while the pose is older than the limits' `mocap_hold_s` (a mocap gap)
  the supervisor holds the last command instead, and at `mocap_timeout_s` the checks abort.
- An estimator that fails `estimator_reset_after` ticks in a row is restarted from the
  measurements: a diverged estimate does not come back by itself.

Abort and end latch: once a flight is over, every later tick returns the same verdict and no
command, until `release()` starts another flight.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from station.common.lifecycle import (
    Controller,
    ControlOutput,
    Estimator,
    SolveStats,
    StateEstimate,
)
from station.estimation.actuators import ActuatorModel
from station.flight.safety import SafetyLimits, SafetySupervisor
from station.params.arena import TakeoffMode, hold_s, paper_arena, takeoff_mode_problem
from station.params.vehicle import VehicleParams, arm_command_si

Phase = Literal["armed", "takeoff", "control", "ended", "aborted"]


@dataclass(frozen=True)
class FlightRules:
    """The experiment's take-off and time limit (the arena's limits are in SafetyLimits); the
    take-off is the arena's (station/params/arena.py) unless given."""

    takeoff_s: float = field(default_factory=lambda: paper_arena().release.takeoff_s)
    """"hold" take-off: the take-off thrust is held this long after the release; then the
    controller commands."""
    takeoff_thrust_gf: float = field(
        default_factory=lambda: paper_arena().release.takeoff_thrust_gf
    )
    takeoff_mode: TakeoffMode = field(default_factory=lambda: paper_arena().release.takeoff_mode)
    """"hold" (the paper's) or "controlled": the controller commands from the release
    (station/params/arena.py, `Release.takeoff_mode`)."""
    max_flight_s: float | None = None
    """The flight ends ("time-limit") after this long; None: no limit."""
    estimator_reset_after: int = 8
    """Consecutive failed estimator steps (0.2 s at 40 Hz) after which it is restarted."""

    def __post_init__(self) -> None:
        if self.takeoff_s < 0 or not math.isfinite(self.takeoff_s):
            raise ValueError(f"FlightRules.takeoff_s must be ≥ 0, got {self.takeoff_s}")
        if self.max_flight_s is not None and not self.max_flight_s > 0:
            raise ValueError(f"FlightRules.max_flight_s must be > 0, got {self.max_flight_s}")
        if self.estimator_reset_after < 1:
            raise ValueError("FlightRules.estimator_reset_after must be at least 1")
        problem = takeoff_mode_problem(self.takeoff_mode, "FlightRules.takeoff_mode")
        if problem:
            raise ValueError(problem)

    @property
    def hold_s(self) -> float:
        """How long the take-off thrust is held before the controller commands (0: controlled)."""
        return hold_s(self.takeoff_mode, self.takeoff_s)


@dataclass(frozen=True)
class TickInput:
    """What a shell knows at a control tick; SI and NED."""

    released: bool
    """The device reports the vehicle released (FLYING); False while ARMED in the releaser."""
    clock_s: float
    """The shell's clock at this tick (monotonic, any origin): the core takes intervals of it."""
    t_s: float
    """Flight time: seconds since the release (ignored before it)."""
    pose_ned: np.ndarray | None
    """The newest pose [p_ned_m (3), euler_rad (3)] motion capture gave (None: never any)."""
    pose_is_new: bool
    """Whether that pose arrived since the last tick (False: no frame this tick, a dropout)."""
    pose_age_s: float
    """How long ago the newest pose was received (inf before the first)."""
    link_age_s: float
    """How long ago the newest device frame was received (inf before the first)."""
    reported_si: np.ndarray | None
    """The output the device reports applying now [F N, δx m, δy m] (None: no telemetry yet)."""


@dataclass(frozen=True)
class TickOutput:
    """The core's decision for one tick."""

    phase: Phase
    u: np.ndarray | None
    """The command to send (SI), or None once the flight has ended or been aborted."""
    abort: str = ""
    """Why the flight is aborted, in words (set on the tick that aborts and every later one)."""
    end: str = ""
    """Why the flight is over: arena-end, floor, time-limit."""
    code: str = ""
    """A short name of the abort's or end's cause (lateral-limit, mocap-lost, arena-end, ...)."""
    estimate: StateEstimate | None = None
    control: ControlOutput | None = None
    """The controller's output (its proposal before the supervisor; the predicted path)."""
    veto: str = ""
    """The supervisor's veto of the proposal in words, on the tick it happened."""
    events: tuple[str, ...] = ()
    """What else happened this tick, in words (an estimator restart), for the event list."""

    @property
    def over(self) -> bool:
        return self.phase in ("ended", "aborted")

    @property
    def controlled(self) -> bool:
        """Whether the controller (not the take-off thrust) chose `u`."""
        return self.phase == "control"


class FlightCore:
    """See the module docstring. One per station; every call from the shell's control thread."""

    def __init__(
        self,
        params: VehicleParams,
        estimator: Estimator,
        controller: Controller,
        limits: SafetyLimits | None = None,
        rules: FlightRules | None = None,
    ) -> None:
        self.params = params
        self.estimator = estimator
        self.controller = controller
        self.rules = rules or FlightRules()
        self.safety = SafetySupervisor(params, limits)
        self.takeoff_u = arm_command_si(self.rules.takeoff_thrust_gf, 0.0, 0.0)
        self.counters: Counter[str] = Counter()
        """estimator failures, controller failures, estimator resets, aborts (over every
        flight); the supervisor keeps its clamps and vetoes (`safety`)."""
        self.actuators = ActuatorModel(params)
        self._verdict: TickOutput | None = None
        self._clock_prev: float | None = None
        self._estimator_failing = 0

    def use(self, estimator: Estimator, controller: Controller) -> None:
        """Fly another estimator and controller (set up by the caller) from the next release."""
        self.estimator, self.controller = estimator, controller

    def release(self) -> None:
        """A new flight starts now: the estimator and controller forget the last one."""
        self._verdict = None
        self._estimator_failing = 0
        self.safety.new_flight(self.takeoff_u)
        _fresh(self.estimator)
        _fresh(self.controller)

    def estimate(self, tick: TickInput) -> tuple[StateEstimate, tuple[str, ...]]:
        """Only the estimator's part of a tick: what acted (the actuator model, fed
        `tick.reported_si`), the estimator's step with its restarts, and nothing else: no safety
        check, no command. For a station running estimate-only (station/runtime/estimate_only.py:
        a recorded flight replayed, a vehicle flown by someone else)."""
        return self._estimate(tick, self._actuators(tick))

    def step(self, tick: TickInput) -> TickOutput:
        """The decision for one tick; see the module docstring."""
        if self._verdict is not None:
            return self._verdict
        u_applied = self._actuators(tick)
        verdict = self.safety.check(tick.pose_ned, tick.pose_age_s, tick.link_age_s)
        if verdict.abort:
            self.safety.note_abort(verdict.abort)
            self.counters["aborts"] += 1
            return self._latch(TickOutput("aborted", None, abort=verdict.abort, code=verdict.code))
        if not tick.released:
            return TickOutput("armed", self.takeoff_u.copy())
        max_s = self.rules.max_flight_s
        if not verdict.end and max_s is not None and tick.t_s >= max_s - 1e-9:
            verdict = type(verdict)(end="time-limit", code="time-limit")
        estimate, events = self._estimate(tick, u_applied)
        if verdict.end:
            return self._latch(
                TickOutput(
                    "ended", None, end=verdict.end, code=verdict.code, estimate=estimate,
                    events=events,
                )
            )  # fmt: skip
        if tick.t_s < self.rules.hold_s - 1e-9:
            return TickOutput("takeoff", self.takeoff_u.copy(), estimate=estimate, events=events)
        out = self.controller.step(estimate, tick.t_s)
        self._note(out.stats, "controller failures")
        if tick.pose_age_s >= self.safety.limits.mocap_hold_s:
            u = self.safety.hold(f"mocap gap ({tick.pose_age_s:.2f} s without a pose)")
        else:
            u = self.safety.command(out.u, out.stats)
        veto = self.safety.last_veto if self.safety.vetoed else ""
        return TickOutput("control", u, estimate=estimate, control=out, veto=veto, events=events)

    # -- helpers ---------------------------------------------------------------------------------
    def _actuators(self, tick: TickInput) -> np.ndarray:
        """The mean actuator output since the last tick (the model, fed the device's report)."""
        dt = 0.0 if self._clock_prev is None else max(0.0, tick.clock_s - self._clock_prev)
        self._clock_prev = tick.clock_s
        reported = self.takeoff_u if tick.reported_si is None else tick.reported_si
        return self.actuators.step(reported, dt)

    def _estimate(
        self, tick: TickInput, u_applied: np.ndarray
    ) -> tuple[StateEstimate, tuple[str, ...]]:
        fresh = tick.pose_is_new and tick.pose_ned is not None
        pose = np.asarray(tick.pose_ned, dtype=float) if fresh else np.full(6, np.nan)
        estimate = self.estimator.step(pose, u_applied, tick.t_s)
        self._note(estimate.stats, "estimator failures")
        self._estimator_failing = 0 if estimate.stats.success else self._estimator_failing + 1
        if self._estimator_failing < self.rules.estimator_reset_after:
            return estimate, ()
        _fresh(self.estimator)
        self._estimator_failing = 0
        self.counters["estimator resets"] += 1
        return estimate, (f"estimator reset after {self.rules.estimator_reset_after} failed steps",)

    def _note(self, stats: SolveStats, counter: str) -> None:
        if not stats.success:
            self.counters[counter] += 1

    def _latch(self, out: TickOutput) -> TickOutput:
        self._verdict = TickOutput(out.phase, None, out.abort, out.end, out.code)
        return out


def _fresh(part: Estimator | Controller) -> None:
    """Forget a previous flight: `reset()` where the object has one, else `setup()` again."""
    reset = getattr(part, "reset", None)
    (reset or part.setup)()
