"""The lockstep shell: the flight core flying the simulated plant in simulated time.

DESIGN.md example 1's second shell (station/runtime/loop.py is the real-time one). Both call the
same `FlightCore` (station/flight/core.py) each tick: estimator, controller, safety supervisor,
take-off hold, estimator restart, the end and abort rules. What this shell adds is the world:
the plant (sim_device/plant.py, with actuator dynamics), a wind scenario (sim_device/wind.py)
and the mocap emulator (sim_device/mocap.py), whose frames pass through the station's one mocap
adapter (station/mocap/adapter.py). Time is simulated: the plant is advanced from event to event
(camera exposures at the mocap rate, control ticks every Δt = 25 ms), so a flight runs far
faster than real time and the same seed gives the same flight.

The experiment (paper §V): the vehicle sits in the releaser at x = 0, 1.5 m up, heading +x, at rest,
while the device is ARMED: mocap streams and the propeller spins up at the take-off thrust
(`PRE_RELEASE_S`, as the real station sends take-off setpoints while ARMED). It is released at t =
0; the core then estimates from the first tick, holds the take-off thrust for `takeoff_s` and
controls after it (a "controlled" take-off, `takeoff_mode`: controls from the first tick), until it
ends the flight (the arena's end, the floor, the time limit) or aborts it (|y| at the lateral limit,
altitude out of band, mocap lost), judged on the measured pose as on the real station. The device's
telemetry is the plant's actuator state at the tick.

`run_flight` returns the time series at the ticks from the release on (index k ↔ t_s[k]), the
flight's metrics and the station's counters (the same names as a real-time flight's).
"""

from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from sim_device.actuators import ActuatorParams
from sim_device.mocap import MocapEmulatorConfig, MocapFrame
from sim_device.plant import PlantError
from sim_device.wind import WindField
from sim_device.world import World
from station.common.lifecycle import Controller, Estimator, SolveStats
from station.flight.core import FlightCore, FlightRules, TickInput, TickOutput
from station.flight.counters import station_counters
from station.flight.metrics import FlightMetrics, flight_metrics
from station.flight.safety import SafetyLimits
from station.mocap.adapter import MocapInput, MocapSample
from station.params.arena import Arena, TakeoffMode, paper_arena
from station.params.vehicle import VehicleParams
from station.runtime.flight_log import FlightLog, mocap_record
from station.simulation.winds import wind_field

PRE_RELEASE_S = 0.075
"""ARMED in the releaser before t = 0: take-off setpoints and the safety checks, three ticks, as
long as the real-time station takes from the device's ARMED to its RELEASED."""
MOCAP_LEAD_S = 0.25
"""Mocap streams from this long before t = 0, so the station has a pose when ARMED."""


@dataclass(frozen=True)
class FlightSettings:
    wind: str = "calm"
    """A scenario of sim_device/wind.py: calm, headwind-1.0, crosswind-1.0, uniform:vx,vy,vz."""
    wind_repeat_m: float | None = None
    """Virtual long arena: the wind pattern repeats along x with this period (e.g. 6 m)."""
    wind_start_s: float = 0.0
    """The wind is zero before this time (a fan switched on mid-flight)."""
    time_limit_s: float = 20.0
    control_dt_s: float = 0.025
    arena: Arena = field(default_factory=paper_arena)
    """Where the flight runs (station/params/arena.py): its fans, and the defaults of the seven
    settings below (the paper's arena's; `in_arena` takes another's)."""
    takeoff_s: float = field(default_factory=lambda: paper_arena().release.takeoff_s)
    takeoff_thrust_gf: float = field(
        default_factory=lambda: paper_arena().release.takeoff_thrust_gf
    )
    takeoff_mode: TakeoffMode = field(default_factory=lambda: paper_arena().release.takeoff_mode)
    """"hold" (the paper's: the take-off thrust for `takeoff_s`) or "controlled" (the controller
    from the release); station/params/arena.py."""
    start_altitude_m: float = field(default_factory=lambda: paper_arena().release.altitude_m)
    arena_length_m: float = field(default_factory=lambda: paper_arena().limits.length_m)
    """The flight ends when x reaches it; math.inf: an unbounded "virtual" arena."""
    lateral_limit_m: float = field(default_factory=lambda: paper_arena().limits.lateral_limit_m)
    seed: int = 0
    """Seeds the wind turbulence and the mocap noise."""
    mocap: MocapEmulatorConfig = field(default_factory=MocapEmulatorConfig)
    actuators: ActuatorParams | None = None
    """The plant's actuators (None: the plant vehicle's, its file's [actuators] table)."""
    plant_params: VehicleParams | None = None
    """The plant's vehicle when it differs from the station's (model mismatch,
    station/params/mismatch.py); None: the station's own."""
    release_east_m: float = 0.0
    """Where the releaser holds the vehicle off the centre line (trial-to-trial jitter)."""
    release_yaw_rad: float = 0.0
    """Its heading in the releaser, rad from +x (`in_arena`: the arena's `release.heading_deg`)."""

    @classmethod
    def in_arena(cls, arena: Arena, **overrides: Any) -> FlightSettings:
        """The settings of a flight in `arena`: its release and limits, then the overrides."""
        values: dict[str, Any] = {
            "arena": arena,
            "takeoff_s": arena.release.takeoff_s,
            "takeoff_thrust_gf": arena.release.takeoff_thrust_gf,
            "takeoff_mode": arena.release.takeoff_mode,
            "start_altitude_m": arena.release.altitude_m,
            "release_yaw_rad": math.radians(arena.release.heading_deg),
            "arena_length_m": arena.limits.length_m,
            "lateral_limit_m": arena.limits.lateral_limit_m,
        }
        return cls(**(values | overrides))

    def __post_init__(self) -> None:
        if not self.control_dt_s > 0 or not self.time_limit_s > 0 or self.takeoff_s < 0:
            raise ValueError("FlightSettings: control_dt_s, time_limit_s > 0, takeoff_s ≥ 0")
        if self.wind_repeat_m is not None and not self.wind_repeat_m > 0:
            raise ValueError(f"FlightSettings.wind_repeat_m must be > 0, got {self.wind_repeat_m}")

    def limits(self) -> SafetyLimits:
        """The core's safety limits for this flight: the arena's, with the overrides."""
        return SafetyLimits.of(
            self.arena, lateral_limit_m=self.lateral_limit_m, arena_length_m=self.arena_length_m
        )

    def rules(self) -> FlightRules:
        return FlightRules(
            takeoff_s=self.takeoff_s,
            takeoff_thrust_gf=self.takeoff_thrust_gf,
            takeoff_mode=self.takeoff_mode,
            max_flight_s=self.time_limit_s,
        )


@dataclass(frozen=True)
class RepeatingWind:
    """A wind field repeated along x every `period_m`: the paper's arena laid end to end."""

    inner: WindField
    period_m: float

    def wind_at(self, p_ned_m: np.ndarray, t_s: float) -> np.ndarray:
        p = np.array(p_ned_m, dtype=float)
        p[0] = math.fmod(p[0], self.period_m) if p[0] >= 0 else p[0]
        return self.inner.wind_at(p, t_s)


@dataclass(frozen=True)
class SwitchedWind:
    """A wind field that is still air before `start_s`."""

    inner: WindField
    start_s: float

    def wind_at(self, p_ned_m: np.ndarray, t_s: float) -> np.ndarray:
        if t_s < self.start_s:
            return np.zeros(3)
        return self.inner.wind_at(p_ned_m, t_s)


@dataclass
class FlightResult:
    """Time series at the control ticks from the release (index k ↔ t_s[k]) and the report."""

    t_s: np.ndarray
    x_true: np.ndarray
    """(K, 12) true state at each tick, before the tick's command."""
    x_hat: np.ndarray
    """(K, 12) the estimate."""
    wind_true_ned_mps: np.ndarray
    wind_hat_ned_mps: np.ndarray
    u: np.ndarray
    """(K, 3) the command sent at each tick, SI (the last tick, which ends the flight, repeats
    the command in force: nothing new is sent)."""
    controlled: np.ndarray
    """(K,) True where the controller (not the take-off command) chose u."""
    estimator_stats: list[SolveStats | None]
    controller_stats: list[SolveStats | None]
    exit_reason: str
    """The code of the core's verdict: arena-end, floor, time-limit (ended), lateral-limit,
    altitude, mocap-lost (aborted), or plant-diverged."""
    metrics: FlightMetrics
    mocap_frames_received: int = 0
    mocap_frames_dropped: int = 0
    aborted: str = ""
    """The abort in words, when the core aborted the flight."""
    counters: dict[str, Any] = field(default_factory=dict)
    """The station's counters (station/flight/counters.py)."""
    ticks: list[TickOutput] = field(default_factory=list, repr=False)
    """The core's output at each tick from the release (for logs and scripts)."""
    log_failure: str | None = None
    """Why the flight log was cut during the flight (which went on without it), else None."""


def _sample(frame: MocapFrame) -> MocapSample:
    return MocapSample(
        frame_number=frame.frame_number,
        capture_time_s=frame.capture_time_s,
        receive_time_s=frame.delivery_time_s,
        position_zup_m=frame.position_zup_m,
        quaternion_xyzw=frame.quaternion_xyzw,
    )


def make_wind(settings: FlightSettings) -> WindField:
    """The flight's wind field: the scenario, repeated and switched on as the settings say."""
    wind: WindField = wind_field(settings.wind, settings.seed, settings.arena)
    if settings.wind_repeat_m is not None:
        wind = RepeatingWind(wind, settings.wind_repeat_m)
    if settings.wind_start_s > 0:
        wind = SwitchedWind(wind, settings.wind_start_s)
    return wind


class _Shell:
    """The emulator's world (sim_device/world.py: plant in the releaser, mocap, floor) on the
    simulated clock, seen through the station's mocap adapter as the real station sees it."""

    def __init__(self, params: VehicleParams, s: FlightSettings, t0_s: float) -> None:
        self.world = World(
            s.plant_params or params, wind=make_wind(s),
            mocap=replace(s.mocap, start_s=-MOCAP_LEAD_S), seed=s.seed,
            start_altitude_m=s.start_altitude_m, actuator_params=s.actuators, t0_s=t0_s,
            start_east_m=s.release_east_m, start_yaw_rad=s.release_yaw_rad,
        )  # fmt: skip
        self.plant = self.world.plant
        self.adapter = MocapInput()
        self.samples: list[tuple[MocapSample, np.ndarray]] = []
        """The samples the last `advance` delivered, with their poses (for the flight log)."""

    def advance(self, t_s: float) -> bool:
        """Integrate to `t_s`, exposing frames on the way; True when a new pose arrived."""
        self.world.advance_to(t_s)
        self.samples = []
        for frame in self.world.delivered(t_s):
            sample = _sample(frame)
            self.samples.append((sample, self.adapter.push(sample)))
        return bool(self.samples)

    def tick_input(self, t_s: float, released: bool, new_pose: bool) -> TickInput:
        return TickInput(
            released=released,
            clock_s=t_s,
            t_s=max(t_s, 0.0),
            pose_ned=self.adapter.pose_ned,
            pose_is_new=new_pose,
            pose_age_s=self.adapter.age_s(t_s),
            link_age_s=0.0,
            # The firmware reports its output: the command after its limits (sim_device/
            # firmware.py), which the plant's actuators then follow.
            reported_si=self.plant.commanded_inputs,
        )


@dataclass(frozen=True)
class _Row:
    t_s: float
    x_true: np.ndarray
    wind_true: np.ndarray
    out: TickOutput
    u: np.ndarray
    """The command in force after the tick (the tick's, or the last one sent)."""


def run_flight(
    params: VehicleParams,
    estimator: Estimator,
    controller: Controller,
    settings: FlightSettings | None = None,
    *,
    log_path: str | Path | None = None,
) -> FlightResult:
    """Fly one trial in lockstep; estimator and controller must have had `setup()` called.

    With `log_path`, every sample goes to an MCAP flight log as on the real station
    (station/runtime/flight_log.py), stamped with the simulated clock from the wall-clock time
    the flight started."""
    s = settings or FlightSettings()
    core = FlightCore(params, estimator, controller, s.limits(), s.rules())
    pre_ticks = round(PRE_RELEASE_S / s.control_dt_s)
    world = _Shell(params, s, t0_s=-pre_ticks * s.control_dt_s)
    plant = world.plant
    counts: Counter[str] = Counter()
    rows: list[_Row] = []
    u_sent = plant.commanded_inputs
    exit_reason, last = "plant-diverged", None
    epoch_ns = time.time_ns()
    log = (
        FlightLog(log_path, clock_ns=lambda: epoch_ns + round(plant.t_s * 1e9), arena=s.arena)
        if log_path is not None
        else None
    )
    k = -pre_ticks
    try:
        while True:
            t = k * s.control_dt_s
            try:
                new_pose = world.advance(t)
            except PlantError as exc:
                _log_event(log, t, f"the plant diverged: {exc}")
                break
            counts["ticks"] += 1
            if k == 0:
                world.world.hardware.release()
                core.release()
                _log_event(log, t, "released")
            last = core.step(world.tick_input(t, k >= 0, new_pose))
            if last.u is not None:
                u_sent = np.asarray(last.u, dtype=float)
                plant.command(u_sent)
                counts["setpoints sent"] += 1
            if k >= 0:
                rows.append(_Row(t, plant.state, plant.true_wind_ned_mps(), last, u_sent))
            if log is not None:
                _log_tick(log, world, t, last, t if k >= 0 else None)
            if last.over:
                exit_reason = last.code
                _log_event(log, t, last.abort or f"flight over: {last.end}")
                break
            k += 1
        result = _result(s, core, world, rows, exit_reason, last, counts)
    finally:
        if log is not None:
            log.close()
    if log is not None:
        result.counters["log records"] = dict(log.counts)
        result.counters["log write failures"] = log.failures
        result.log_failure = log.failure
    return result


def _log_tick(
    log: FlightLog, world: _Shell, t_s: float, out: TickOutput, t_flight_s: float | None
) -> None:
    for sample, pose in world.samples:
        log.write("/mocap", mocap_record(t_s, sample, pose))
    log.write_tick(t_s, out, t_flight_s)
    log.write("/truth", world.world.truth())


def _log_event(log: FlightLog | None, t_s: float, text: str) -> None:
    if log is not None:
        log.write("/events", {"t_s": t_s, "text": text})


def _result(
    s: FlightSettings,
    core: FlightCore,
    world: _Shell,
    rows: list[_Row],
    exit_reason: str,
    last: TickOutput | None,
    counts: Counter[str],
) -> FlightResult:
    nan12, nan3 = np.full(12, np.nan), np.full(3, np.nan)
    ticks = [r.out for r in rows]
    x_true = np.array([r.x_true for r in rows]).reshape(-1, 12)
    u = np.array([r.u for r in rows]).reshape(-1, 3)
    # The tick that ends the flight counts as controlled once the controller has taken over.
    hold = s.rules().hold_s
    controlled = np.array(
        [r.out.controlled or (r.out.over and r.t_s >= hold - 1e-9) for r in rows],
        dtype=bool,
    )
    adapter = world.adapter
    counts["mocap frames"] = adapter.samples_received
    counts["mocap missed"] = adapter.frames_missed
    return FlightResult(
        t_s=np.array([r.t_s for r in rows]),
        x_true=x_true,
        x_hat=np.array([nan12 if o.estimate is None else o.estimate.x for o in ticks]).reshape(
            -1, 12
        ),
        wind_true_ned_mps=np.array([r.wind_true for r in rows]).reshape(-1, 3),
        wind_hat_ned_mps=np.array(
            [nan3 if o.estimate is None else o.estimate.wind_ned_mps for o in ticks]
        ).reshape(-1, 3),
        u=u,
        controlled=controlled,
        estimator_stats=[None if o.estimate is None else o.estimate.stats for o in ticks],
        controller_stats=[None if o.control is None else o.control.stats for o in ticks],
        exit_reason=exit_reason,
        metrics=flight_metrics(x_true, u, controlled, s.start_altitude_m, s.control_dt_s),
        mocap_frames_received=adapter.samples_received,
        mocap_frames_dropped=world.world.mocap.frames_dropped,
        aborted="" if last is None else last.abort,
        counters=station_counters(core, counts),
        ticks=ticks,
    )
