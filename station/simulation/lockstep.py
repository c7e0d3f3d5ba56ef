"""The lockstep runner: the station's estimator and controller flying the simulated plant.

One shell of DESIGN.md example 1. The plant (sim_device/plant.py, with actuator dynamics), a wind
scenario (sim_device/wind.py) and the mocap emulator (sim_device/mocap.py) stand in for the world;
frames pass through the station's one mocap adapter (station/mocap/adapter.py) into an Estimator and
a Controller (station/common/lifecycle.py) exactly as in the real-time loop, but time is simulated:
the plant is advanced from event to event (camera exposures at the mocap rate, control ticks every
Δt = 25 ms), so a flight runs far faster than real time and the same seed gives the same flight.

The experiment (paper §V): the vehicle leaves the releaser at t = 0 at x = 0, 1.5 m altitude,
heading +x, at rest, with the propeller at the take-off thrust (10 gf) and the mass at neutral.
The estimator runs from the first mocap frame (so its horizon is full when control starts); the
controller takes over after `takeoff_s` (1 s; the transient with large α). The flight ends when
|y| ≥ 2 m, x ≥ the arena length (6 m; None for an unbounded "virtual" arena), the vehicle
reaches the floor, or at the time limit.

At each tick the estimator gets the newest pose delivered since the last tick (stale by the mocap
latency and the frame's age), or a NaN pose when none arrived (a dropout: the convention of the
estimators), and what acted since the last tick: by default the mean of the actuator states
the device's telemetry reports (firmware_protocol Telemetry: thrust_gf, delta_x_mm, delta_y_mm
applied) at the interval's two ends, or the command sent (`estimator_input = "command"`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from sim_device.actuators import ActuatorParams
from sim_device.mocap import MocapEmulator, MocapEmulatorConfig, MocapFrame
from sim_device.plant import Plant, PlantError
from sim_device.wind import WindField, parse_wind_scenario
from station.common.lifecycle import Controller, Estimator, SolveStats, StateEstimate
from station.flight.metrics import FlightMetrics, flight_metrics
from station.mocap.adapter import MocapInput, MocapSample
from station.params.vehicle import GF_TO_N, VehicleParams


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
    takeoff_s: float = 1.0
    takeoff_thrust_gf: float = 10.0
    start_altitude_m: float = 1.5
    arena_length_m: float | None = 6.0
    lateral_limit_m: float = 2.0
    seed: int = 0
    """Seeds the wind turbulence and the mocap noise."""
    estimator_input: Literal["command", "telemetry"] = "telemetry"
    """What the estimator is told was applied over the last interval: the command sent
    ("command"), or the mean of the actuator states the device reports in its telemetry at the
    interval's two ends ("telemetry"; the actuators lag the command)."""
    mocap: MocapEmulatorConfig = field(default_factory=MocapEmulatorConfig)
    actuators: ActuatorParams = field(default_factory=ActuatorParams)

    def __post_init__(self) -> None:
        if not self.control_dt_s > 0 or not self.time_limit_s > 0 or self.takeoff_s < 0:
            raise ValueError("FlightSettings: control_dt_s, time_limit_s > 0, takeoff_s ≥ 0")
        if self.wind_repeat_m is not None and not self.wind_repeat_m > 0:
            raise ValueError(f"FlightSettings.wind_repeat_m must be > 0, got {self.wind_repeat_m}")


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
    """Time series at the control ticks (index k ↔ t_s[k]) and the flight's metrics."""

    t_s: np.ndarray
    x_true: np.ndarray
    """(K, 12) true state at each tick, before the tick's command."""
    x_hat: np.ndarray
    """(K, 12) the estimate (NaN before the first mocap frame)."""
    wind_true_ned_mps: np.ndarray
    wind_hat_ned_mps: np.ndarray
    u: np.ndarray
    """(K, 3) the command sent at each tick, SI."""
    controlled: np.ndarray
    """(K,) True where the controller (not the take-off command) chose u."""
    estimator_stats: list[SolveStats | None]
    controller_stats: list[SolveStats | None]
    exit_reason: str
    metrics: FlightMetrics
    mocap_frames_received: int = 0
    mocap_frames_dropped: int = 0


def start_state(altitude_m: float) -> np.ndarray:
    """At rest in the releaser: x = y = 0, the given altitude, level, heading +x."""
    x0 = np.zeros(12)
    x0[2] = -altitude_m
    return x0


def _sample(frame: MocapFrame) -> MocapSample:
    return MocapSample(
        frame_number=frame.frame_number,
        capture_time_s=frame.capture_time_s,
        receive_time_s=frame.delivery_time_s,
        position_zup_m=frame.position_zup_m,
        quaternion_xyzw=frame.quaternion_xyzw,
    )


def _exit_reason(x: np.ndarray, t_s: float, settings: FlightSettings) -> str | None:
    if abs(x[1]) >= settings.lateral_limit_m:
        return "lateral-limit"
    if settings.arena_length_m is not None and x[0] >= settings.arena_length_m:
        return "arena-end"
    if x[2] >= 0.0:
        return "floor"
    if t_s >= settings.time_limit_s - 1e-9:
        return "time-limit"
    return None


def _safe_command(u: Any, previous: np.ndarray) -> np.ndarray:
    """The controller's command, or the previous one if it is malformed or not finite."""
    try:
        u = np.asarray(u, dtype=float).reshape(3)
    except (TypeError, ValueError):
        return previous
    return u if np.all(np.isfinite(u)) else previous


def run_flight(
    params: VehicleParams,
    estimator: Estimator,
    controller: Controller,
    settings: FlightSettings | None = None,
) -> FlightResult:
    """Fly one trial in lockstep; estimator and controller must have had `setup()` called."""
    s = settings or FlightSettings()
    wind: WindField = parse_wind_scenario(s.wind, seed=s.seed)
    if s.wind_repeat_m is not None:
        wind = RepeatingWind(wind, s.wind_repeat_m)
    if s.wind_start_s > 0:
        wind = SwitchedWind(wind, s.wind_start_s)
    u_takeoff = np.array([s.takeoff_thrust_gf * GF_TO_N, 0.0, 0.0])
    x0 = start_state(s.start_altitude_m)
    plant = Plant(params, x0, u0=u_takeoff, actuator_params=s.actuators, wind=wind)
    mocap = MocapEmulator(s.mocap, seed=s.seed + 1)
    adapter = MocapInput()

    ts, xs, x_hats, w_true, w_hats, us, controlled = [], [], [], [], [], [], []
    est_stats: list[SolveStats | None] = []
    ctl_stats: list[SolveStats | None] = []
    u_prev = u_takeoff.copy()
    applied_prev = plant.applied_inputs
    nan12, nan3 = np.full(12, np.nan), np.full(3, np.nan)
    exit_reason = "time-limit"
    k = 0
    while True:
        t_tick = k * s.control_dt_s
        try:
            # max(0, ·): a capture and a tick may coincide to within rounding.
            while mocap.next_capture_s <= t_tick + 1e-12:
                plant.step(max(0.0, mocap.next_capture_s - plant.t_s))
                mocap.capture(plant.state)
            plant.step(max(0.0, t_tick - plant.t_s))
        except PlantError:
            exit_reason = "plant-diverged"
            break
        pose = None
        for frame in mocap.delivered(t_tick):
            pose = adapter.push(_sample(frame))
        if pose is None and adapter.latest is not None:
            pose = np.full(6, np.nan)  # no new frame since the last tick: a dropout
        x_true = plant.state
        reason = _exit_reason(x_true, t_tick, s)

        estimate: StateEstimate | None = None
        if pose is not None:
            applied_now = plant.applied_inputs
            u_estimator = (
                u_prev if s.estimator_input == "command" else 0.5 * (applied_prev + applied_now)
            )
            estimate = estimator.step(pose, u_estimator, t_tick)
        # The last tick is recorded for its state and estimate: its command is never applied.
        u, out_stats, is_controlled = u_takeoff, None, False
        if reason is not None:
            u, is_controlled = u_prev, t_tick >= s.takeoff_s - 1e-9
        elif estimate is not None and t_tick >= s.takeoff_s - 1e-9:
            out = controller.step(estimate, t_tick)
            u, out_stats, is_controlled = _safe_command(out.u, u_prev), out.stats, True

        ts.append(t_tick)
        xs.append(x_true)
        x_hats.append(nan12 if estimate is None else np.asarray(estimate.x, dtype=float))
        w_true.append(plant.true_wind_ned_mps())
        w_hats.append(nan3 if estimate is None else np.asarray(estimate.wind_ned_mps, dtype=float))
        us.append(u)
        controlled.append(is_controlled)
        est_stats.append(None if estimate is None else estimate.stats)
        ctl_stats.append(out_stats)
        if reason is not None:
            exit_reason = reason
            break
        plant.command(u)
        u_prev = u
        applied_prev = plant.applied_inputs
        k += 1

    x_true_arr = np.array(xs)
    u_arr = np.array(us)
    controlled_arr = np.array(controlled, dtype=bool)
    return FlightResult(
        t_s=np.array(ts),
        x_true=x_true_arr,
        x_hat=np.array(x_hats),
        wind_true_ned_mps=np.array(w_true),
        wind_hat_ned_mps=np.array(w_hats),
        u=u_arr,
        controlled=controlled_arr,
        estimator_stats=est_stats,
        controller_stats=ctl_stats,
        exit_reason=exit_reason,
        metrics=flight_metrics(
            x_true_arr, u_arr, controlled_arr, s.start_altitude_m, s.control_dt_s
        ),
        mocap_frames_received=adapter.samples_received,
        mocap_frames_dropped=mocap.frames_dropped,
    )
