"""`rgblimp bound`: the best final lateral offset ANY controller could reach in a wind scenario.

Before tuning a controller against a target ("|ψ| ≤ 5° and final |y| < 0.35 m in the 1.0 m/s
crosswind"), ask whether the target is reachable at all on this vehicle, with these actuators and
this wind. station/experiments/bound.py flies the take-off in lockstep (as `rgblimp compare`
does), then solves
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

from sim_device.actuators import ActuatorParams
from station.commands.winds import check_wind
from station.common.errors import UserError
from station.experiments.bound import bound_report
from station.flight import catalogue
from station.params.vehicle import load_vehicle
from station.problems.flight_bound import BoundSettings
from station.simulation.winds import wind_field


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
        help=f"fly these too ({', '.join(catalogue.NAMES)}; '' for none)",
    )
    p.add_argument("--steps", type=int, default=90, help="intervals of the solved flight (90)")
    p.add_argument("--seed", type=int, default=0, help="turbulence seed of the controller flights")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    field = wind_field(check_wind("--wind", args.wind))
    names = [n.strip() for n in args.controllers.split(",") if n.strip()]
    for name in names:
        if name not in catalogue.NAMES:
            raise UserError(
                f"--controllers: unknown {name!r} (known: {', '.join(catalogue.NAMES)})"
            )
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
    settings = BoundSettings(
        max_abs_psi_deg=args.psi_max_deg,
        altitude_band_m=args.altitude_band_m or None,
        thrust_time_constant_s=actuators.thrust_time_constant_s,
        mass_rate_limit_mps=actuators.mass_rate_limit_mps,
        steps=args.steps,
    )
    report = bound_report(
        params, args.wind, field, settings, actuators, onset_speed_mps=args.onset_speed,
        target_abs_y_m=args.target_y_m, controllers=names, seed=args.seed,
    )  # fmt: skip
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
