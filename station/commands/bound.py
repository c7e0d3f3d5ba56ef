"""`rgblimp bound`: the best final lateral offset ANY controller could reach in a wind scenario.

Before tuning a controller against a target ("|ψ| ≤ 5° and final |y| < 0.35 m in the 1.0 m/s
crosswind"), ask whether the target is reachable at all on this vehicle, with these actuators and
this wind. The command flies the take-off in lockstep (as `rgblimp compare` does), then solves
station/problems/flight_bound.py from there to the arena's end: the smallest final |y| with the
heading and altitude constraints, once allowed to anticipate the wind and once not (the line held
until the wind is first felt). It checks the optimum by replaying it on the plant (mean wind, no
turbulence), and flies the given controllers in the same scenario to show how far they are from it.

JSON (`--json`): {"vehicle", "wind", "constraints": {...}, "onset_x_m", "target_abs_y_m",
"bounds": {"anticipating": B, "non_anticipating": B}, "controllers": [C]} with
B = {"success", "status", "iterations", "final_y_m", "final_abs_y_m", "max_abs_y_m",
"max_abs_psi_deg", "duration_s", "min_altitude_m", "max_altitude_m", "meets_target",
"replay": {"ideal_actuators_final_y_m", "plant_actuators_final_y_m",
"plant_actuators_max_abs_psi_deg"}} and C = {"controller", "final_y_m", "max_abs_psi_deg",
"min_altitude_m", "max_altitude_m", "meets_target", "exit_reason"}.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from typing import Any

import casadi as ca
import numpy as np

from sim_device.actuators import IDEAL_ACTUATORS, ActuatorParams
from sim_device.plant import Plant
from sim_device.wind import FanJet, UniformWind, WindScenarioError, parse_wind_scenario
from station.common.errors import UserError
from station.control.open_loop import OpenLoopController
from station.estimation.pose_filter import PoseFilterEstimator
from station.flight.catalogue import PAIRS, make_pair
from station.params.vehicle import GF_TO_N, VehicleParams, load_vehicle
from station.problems.flight_bound import (
    BoundResult,
    BoundSettings,
    onset_x_m,
    replay_commands,
    solve_bound,
)
from station.simulation.lockstep import FlightSettings, run_flight

REPLAY_SUBSTEPS = 5


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("bound", help="the best final |y| any controller could reach")
    p.add_argument("--wind", default="crosswind-1.0", help="a fan or uniform wind scenario")
    p.add_argument("--vehicle", default="rgblimp-q")
    p.add_argument("--psi-max-deg", type=float, default=5.0, help="|ψ| limit (5)")
    p.add_argument(
        "--altitude-band-m",
        type=float,
        default=0.3,
        help="|altitude − 1.5 m| limit (0.3; 0 = none: only the floor, 0.2 m, so the vehicle may "
        "dive under the jet)",
    )
    p.add_argument(
        "--mass-rate-mmps",
        type=float,
        default=None,
        help="fastest the moving mass moves, mm/s (default: the vehicle's, 100)",
    )
    p.add_argument(
        "--onset-speed",
        type=float,
        default=0.1,
        help="the wind is 'felt' from this mean speed on, m/s (0.1)",
    )
    p.add_argument("--target-y-m", type=float, default=0.35, help="final |y| target (0.35)")
    p.add_argument(
        "--controllers",
        default="mhe-mpc-fast,pid",
        help=f"fly these too ({', '.join(PAIRS)}; '' for none)",
    )
    p.add_argument("--steps", type=int, default=90, help="intervals of the solved flight (90)")
    p.add_argument("--seed", type=int, default=0, help="turbulence seed of the controller flights")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(run=run)


def _wind_expression(field: Any):
    if isinstance(field, FanJet):
        return lambda p: ca.vertcat(*field.mean_wind_expression(p, ca))
    if isinstance(field, UniformWind):
        return lambda p: ca.DM(field.velocity_ned_mps)
    raise UserError(f"--wind: no mean-field expression for {type(field).__name__}")


def _mean_field(field: Any):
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
        dataclasses.replace(settings, time_limit_s=settings.takeoff_s, arena_length_m=None),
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
    mean = _MeanWind(_mean_field(field))
    ideal = not actuators.enabled
    plant = Plant(params, x0, u0=result.applied[0], actuator_params=actuators, wind=mean)
    states = [plant.state]
    commands = None if ideal else replay_commands(result, actuators.mass_time_constant_s)
    for k in range(len(result.t_s) - 1):
        dt = result.t_s[k + 1] - result.t_s[k]
        if ideal:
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


def _bound_entry(
    params: VehicleParams,
    field: Any,
    result: BoundResult,
    x0: np.ndarray,
    target: float,
    actuators: ActuatorParams,
) -> dict[str, Any]:
    entry = result.summary()
    entry["meets_target"] = bool(result.success and abs(result.final_y_m) < target)
    ideal = replay(params, field, result, x0, IDEAL_ACTUATORS)
    lagged = replay(params, field, result, x0, actuators)
    entry["replay"] = {
        "ideal_actuators_final_y_m": float(ideal[-1, 1]),
        "plant_actuators_final_y_m": float(lagged[-1, 1]),
        "plant_actuators_max_abs_psi_deg": float(np.degrees(np.abs(lagged[:, 5]).max())),
    }
    return entry


def _controller_entry(params, name, wind, seed, actuators, target, psi_max) -> dict[str, Any]:
    estimator, controller = make_pair(name, params)
    estimator.setup()
    controller.setup()
    flight = run_flight(
        params, estimator, controller, FlightSettings(wind=wind, seed=seed, actuators=actuators)
    )
    m = flight.metrics
    altitude = -flight.x_true[flight.controlled, 2]
    return {
        "controller": name,
        "final_y_m": m.final_y_m,
        "max_abs_psi_deg": m.max_abs_psi_deg,
        "min_altitude_m": float(altitude.min()),
        "max_altitude_m": float(altitude.max()),
        "meets_target": bool(abs(m.final_y_m) < target and m.max_abs_psi_deg <= psi_max),
        "exit_reason": flight.exit_reason,
    }


def run(args: argparse.Namespace) -> int:
    try:
        field = parse_wind_scenario(args.wind)
    except WindScenarioError as exc:
        raise UserError(f"--wind: {exc}") from None
    names = [n.strip() for n in args.controllers.split(",") if n.strip()]
    for name in names:
        if name not in PAIRS:
            raise UserError(f"--controllers: unknown {name!r} (known: {', '.join(PAIRS)})")
    for option, value in (
        ("--psi-max-deg", args.psi_max_deg),
        ("--mass-rate-mmps", 1.0 if args.mass_rate_mmps is None else args.mass_rate_mmps),
        ("--target-y-m", args.target_y_m),
    ):
        if not value > 0:
            raise UserError(f"{option} must be > 0, got {value}")
    if args.altitude_band_m < 0 or args.steps < 10:
        raise UserError("--altitude-band-m must be ≥ 0 and --steps at least 10")
    params = load_vehicle(args.vehicle)
    if params.arm is None:
        raise UserError(
            f"--vehicle {args.vehicle}: the bound needs the moving-mass arm (rgblimp-q)"
        )
    actuators = ActuatorParams.of(params)
    if args.mass_rate_mmps is not None:
        actuators = dataclasses.replace(actuators, mass_rate_limit_mps=args.mass_rate_mmps * 1e-3)
    x0, applied0 = takeoff_state(params, args.wind, actuators)
    settings = BoundSettings(
        max_abs_psi_deg=args.psi_max_deg,
        altitude_band_m=args.altitude_band_m or None,
        thrust_time_constant_s=actuators.thrust_time_constant_s,
        mass_rate_limit_mps=actuators.mass_rate_limit_mps,
        steps=args.steps,
    )
    altitude = settings.altitude_m
    onset = onset_x_m(_mean_field(field), altitude, args.onset_speed)
    wind = _wind_expression(field)
    bounds = {}
    for kind, onset_x in (("anticipating", None), ("non_anticipating", onset)):
        # A solve takes seconds to minutes: say what is running (stderr keeps --json clean).
        print(f"solving the {kind.replace('_', '-')} bound ...", file=sys.stderr, flush=True)
        kind_settings = dataclasses.replace(settings, onset_x_m=onset_x)
        result = solve_bound(params, wind, x0, applied0, kind_settings)
        bounds[kind] = _bound_entry(params, field, result, x0, args.target_y_m, actuators)
    report = {
        "vehicle": args.vehicle,
        "wind": args.wind,
        "constraints": {
            "max_abs_psi_deg": args.psi_max_deg,
            "altitude_m": settings.altitude_m,
            "altitude_band_m": settings.altitude_band_m,
            "mass_rate_limit_mmps": actuators.mass_rate_limit_mps * 1e3,
            "thrust_time_constant_s": settings.thrust_time_constant_s,
            "onset_speed_mps": args.onset_speed,
            "floor_altitude_m": settings.floor_altitude_m,
        },
        "onset_x_m": onset,
        "target_abs_y_m": args.target_y_m,
        "bounds": bounds,
        "controllers": [
            _controller_entry(
                params, n, args.wind, args.seed, actuators, args.target_y_m, args.psi_max_deg
            )
            for n in names
        ],
    }
    if args.json:
        json.dump(report, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        _print(report)
    return 0


def _print(report: dict[str, Any]) -> None:
    c = report["constraints"]
    band = "none" if c["altitude_band_m"] is None else f"±{c['altitude_band_m']:g} m"
    print(
        f"{report['wind']}, {report['vehicle']}: |ψ| ≤ {c['max_abs_psi_deg']:g}°, altitude "
        f"{c['altitude_m']:g} m {band}, moving mass ≤ {c['mass_rate_limit_mmps']:g} mm/s; "
        f"wind first felt at x = {report['onset_x_m']} m; target final |y| < "
        f"{report['target_abs_y_m']:g} m"
    )
    print(f"{'':22}{'final y m':>10}{'max |ψ| °':>11}{'altitude m':>13}  meets  note")
    for kind, b in report["bounds"].items():
        note = (
            f"{b['status']}; replayed on the plant: {b['replay']['plant_actuators_final_y_m']:+.2f}"
        )
        print(
            f"{'bound, ' + kind.replace('_', '-'):22}{b['final_y_m']:>+10.2f}"
            f"{b['max_abs_psi_deg']:>11.1f}{b['min_altitude_m']:>7.2f}-{b['max_altitude_m']:.2f}"
            f"  {'yes' if b['meets_target'] else 'no':5}  {note}"
        )
    for f in report["controllers"]:
        print(
            f"{f['controller']:22}{f['final_y_m']:>+10.2f}{f['max_abs_psi_deg']:>11.1f}"
            f"{f['min_altitude_m']:>7.2f}-{f['max_altitude_m']:.2f}"
            f"  {'yes' if f['meets_target'] else 'no':5}  {f['exit_reason']}"
        )
