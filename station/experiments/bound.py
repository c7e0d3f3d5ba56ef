"""The performance bound, solved and checked: what any controller could reach in a wind.

Flies the take-off in lockstep (the flight core, as `rgblimp compare` does), then solves
station/problems/flight_bound.py from there to the arena's end, once allowed to anticipate the
wind and once not (the line held until the wind is first felt); replays each optimum on the
plant (mean wind, no turbulence) with ideal and with the plant's actuators, and flies the given
controllers in the same scenario beside it. `rgblimp bound` prints the report
(station/commands/bound.py documents its JSON).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from typing import Any

import casadi as ca
import numpy as np

from firmware_protocol.state import DOWN, EAST, YAW
from sim_device.actuators import IDEAL_ACTUATORS, ActuatorParams
from sim_device.plant import Plant
from sim_device.wind import FanJet, UniformWind, WindField
from station.common.errors import UserError
from station.control.open_loop import OpenLoopController
from station.estimation.pose_filter import PoseFilterEstimator
from station.flight.catalogue import make_pair
from station.params.vehicle import GF_TO_N, VehicleParams
from station.problems.flight_bound import (
    BoundResult,
    BoundSettings,
    onset_x_m,
    replay_commands,
    solve_bound,
)
from station.simulation.lockstep import FlightSettings, run_flight

REPLAY_SUBSTEPS = 5


def wind_expression(field: Any) -> Any:
    """The field's mean wind as a CasADi function of the position (what the optimiser sees)."""
    if isinstance(field, FanJet):
        return lambda p: ca.vertcat(*field.mean_wind_expression(p, ca))
    if isinstance(field, UniformWind):
        return lambda p: ca.DM(field.velocity_ned_mps)
    raise UserError(f"no mean-field expression for the wind {type(field).__name__}")


def mean_field(field: Any) -> Any:
    """The field's mean wind as a function of the position (numbers)."""
    return field.mean_wind_at if isinstance(field, FanJet) else (lambda p: field.wind_at(p, 0.0))


def takeoff_state(params: VehicleParams, wind: str, actuators: ActuatorParams) -> tuple:
    """The state and actuators at the end of the paper's take-off (10 gf for 1 s)."""
    estimator, controller = PoseFilterEstimator(), OpenLoopController(params)
    estimator.setup()
    controller.setup()
    settings = FlightSettings(wind=wind, actuators=actuators)
    flight = run_flight(
        params,
        estimator,
        controller,
        dataclasses.replace(settings, time_limit_s=settings.takeoff_s, arena_length_m=math.inf),
    )
    applied = np.array([settings.takeoff_thrust_gf * GF_TO_N, 0.0, 0.0])
    return flight.x_true[-1], applied


def replay(
    params: VehicleParams,
    field: Any,
    result: BoundResult,
    x0: np.ndarray,
    actuators: ActuatorParams,
) -> np.ndarray:
    """Fly the bound's inputs on the plant (mean wind): with ideal actuators the solved actuator
    path itself (linear between nodes, finely sampled); with lagged ones `replay_commands`."""
    mean = _MeanWind(mean_field(field))
    ideal = not actuators.enabled
    plant = Plant(params, x0, u0=result.applied[0], actuator_params=actuators, wind=mean)
    states = [plant.state]
    commands = None if ideal else replay_commands(result, actuators.mass_time_constant_s)
    for k in range(len(result.t_s) - 1):
        dt = result.t_s[k + 1] - result.t_s[k]
        if commands is None:  # ideal actuators
            for j in range(REPLAY_SUBSTEPS):
                s = (j + 0.5) / REPLAY_SUBSTEPS
                plant.command((1 - s) * result.applied[k] + s * result.applied[k + 1])
                plant.step(dt / REPLAY_SUBSTEPS)
        else:
            plant.command(commands[k])
            plant.step(dt)
        states.append(plant.state)
    return np.array(states)


@dataclasses.dataclass(frozen=True)
class _MeanWind:
    """A field's mean (no turbulence) as a plant wind."""

    mean_at: Any

    def wind_at(self, p_ned_m: np.ndarray, t_s: float) -> np.ndarray:
        return self.mean_at(p_ned_m)


def bound_entry(
    params: VehicleParams,
    field: Any,
    result: BoundResult,
    x0: np.ndarray,
    target: float,
    actuators: ActuatorParams,
) -> dict[str, Any]:
    """A bound's figures, and its inputs replayed on the plant with ideal and lagged actuators."""
    entry = result.summary()
    entry["meets_target"] = bool(result.success and abs(result.final_y_m) < target)
    ideal = replay(params, field, result, x0, IDEAL_ACTUATORS)
    lagged = replay(params, field, result, x0, actuators)
    entry["replay"] = {
        "ideal_actuators_final_y_m": float(ideal[-1, EAST]),
        "plant_actuators_final_y_m": float(lagged[-1, EAST]),
        "plant_actuators_max_abs_psi_deg": float(np.degrees(np.abs(lagged[:, YAW]).max())),
    }
    return entry


def controller_entry(
    params: VehicleParams,
    name: str,
    wind: str,
    seed: int,
    actuators: ActuatorParams,
    target: float,
    psi_max: float,
) -> dict[str, Any]:
    """A controller flown in the same scenario (the flight core in lockstep), judged alike."""
    estimator, controller = make_pair(name, params)
    estimator.setup()
    controller.setup()
    flight = run_flight(
        params, estimator, controller, FlightSettings(wind=wind, seed=seed, actuators=actuators)
    )
    m = flight.metrics
    altitude = -flight.x_true[flight.controlled, DOWN]
    return {
        "controller": name,
        "final_y_m": m.final_y_m,
        "max_abs_psi_deg": m.max_abs_psi_deg,
        "min_altitude_m": float(altitude.min()),
        "max_altitude_m": float(altitude.max()),
        "meets_target": bool(abs(m.final_y_m) < target and m.max_abs_psi_deg <= psi_max),
        "exit_reason": flight.exit_reason,
    }


def bound_report(
    params: VehicleParams,
    wind_name: str,
    field: WindField,
    settings: BoundSettings,
    actuators: ActuatorParams,
    *,
    onset_speed_mps: float,
    target_abs_y_m: float,
    controllers: list[str],
    seed: int,
) -> dict[str, Any]:
    """Both bounds, their replays and the controllers' flights (the report's shape: see
    station/commands/bound.py)."""
    x0, applied0 = takeoff_state(params, wind_name, actuators)
    altitude = settings.altitude_m
    onset = onset_x_m(mean_field(field), altitude, onset_speed_mps)
    wind = wind_expression(field)
    bounds = {}
    for kind, onset_x in (("anticipating", None), ("non_anticipating", onset)):
        # A solve takes seconds to minutes: say what is running (stderr keeps --json clean).
        print(f"solving the {kind.replace('_', '-')} bound ...", file=sys.stderr, flush=True)
        kind_settings = dataclasses.replace(settings, onset_x_m=onset_x)
        result = solve_bound(params, wind, x0, applied0, kind_settings)
        bounds[kind] = bound_entry(params, field, result, x0, target_abs_y_m, actuators)
    report = {
        "vehicle": params.name,
        "wind": wind_name,
        "constraints": {
            "max_abs_psi_deg": settings.max_abs_psi_deg,
            "altitude_m": settings.altitude_m,
            "altitude_band_m": settings.altitude_band_m,
            "mass_rate_limit_mmps": actuators.mass_rate_limit_mps * 1e3,
            "thrust_time_constant_s": settings.thrust_time_constant_s,
            "onset_speed_mps": onset_speed_mps,
            "floor_altitude_m": settings.floor_altitude_m,
        },
        "onset_x_m": onset,
        "target_abs_y_m": target_abs_y_m,
        "bounds": bounds,
        "controllers": [
            controller_entry(
                params, n, wind_name, seed, actuators, target_abs_y_m, settings.max_abs_psi_deg
            )
            for n in controllers
        ],
    }
    return report
