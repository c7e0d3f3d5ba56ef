"""`rgblimp fly`: fly the emulated blimp through the paper's experiment and say where it went.

The flight runs in lockstep (station.lockstep): the plant with its actuator dynamics, the chosen
wind, the mocap emulator, the station's estimator and controller. It prints the track once a
second and the outcome; `--json` prints the same as one document.
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from station.errors import UserError
from station.lockstep import FlightResult, FlightSettings, run_flight
from station.open_loop import OpenLoopController
from station.pid import PidController
from station.pose_filter import PoseFilterEstimator
from station.vehicle import load_vehicle

CONTROLLERS = ("open-loop", "pid")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "fly",
        help="fly the emulated blimp along the arena and print where it went",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--vehicle", default="rgblimp-q", help="vehicle name or .toml (rgblimp-q)")
    p.add_argument("--controller", choices=CONTROLLERS, default="open-loop")
    p.add_argument(
        "--wind", default="calm", help="calm, headwind-1.0, crosswind-0.5, uniform:vx,vy,vz"
    )
    p.add_argument("--duration", type=float, default=12.0, help="time limit, s (12)")
    p.add_argument("--seed", type=int, default=0, help="seeds turbulence and mocap noise")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(run=run)


def _build(name: str, params):
    if name == "pid":
        return PoseFilterEstimator(), PidController(params)
    return PoseFilterEstimator(), OpenLoopController(params)


def _track(result: FlightResult, every_s: float = 1.0) -> list[dict[str, float]]:
    rows, next_t = [], 0.0
    last = len(result.t_s) - 1
    for k, t in enumerate(result.t_s):
        if t + 1e-9 >= next_t or k == last:
            x = result.x_true[k]
            rows.append(
                {
                    "t_s": round(float(t), 3),
                    "x_m": float(x[0]),
                    "y_m": float(x[1]),
                    "altitude_m": float(-x[2]),
                    "heading_deg": math.degrees(float(x[5])),
                    "speed_mps": float(np.linalg.norm(x[6:9])),
                }
            )
            next_t += every_s
    return rows


def run(args: argparse.Namespace) -> int:
    if not args.duration > 0:
        raise UserError(f"--duration must be positive, got {args.duration}")
    params = load_vehicle(args.vehicle)
    if params.arm is None:
        raise UserError(f"vehicle {params.name!r} has no continuum arm; fly needs one (rgblimp-q)")
    try:
        settings = FlightSettings(wind=args.wind, time_limit_s=args.duration, seed=args.seed)
        estimator, controller = _build(args.controller, params)
        estimator.setup()
        controller.setup()
        result = run_flight(params, estimator, controller, settings)
    except ValueError as exc:  # a bad wind scenario or setting, worded by its module
        raise UserError(str(exc)) from None
    track = _track(result)
    report = {
        "vehicle": params.name,
        "controller": args.controller,
        "wind": args.wind,
        "exit_reason": result.exit_reason,
        "track": track,
        "metrics": result.metrics.as_dict(),
    }
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(f"{params.name}, {args.controller}, wind {args.wind}: released at x = 0, 1.5 m up")
    print(f"{'t s':>6} {'x m':>7} {'y m':>7} {'alt m':>7} {'head deg':>9} {'V m/s':>6}")
    for r in track:
        print(
            f"{r['t_s']:6.1f} {r['x_m']:7.2f} {r['y_m']:7.2f} {r['altitude_m']:7.2f}"
            f" {r['heading_deg']:9.1f} {r['speed_mps']:6.2f}"
        )
    m = result.metrics
    end = track[-1]
    print(
        f"ended after {m.duration_s:.1f} s ({result.exit_reason}) at x = {end['x_m']:.2f} m,"
        f" y = {end['y_m']:+.2f} m, altitude {end['altitude_m']:.2f} m;"
        f" RMSE y {m.rmse_y_m:.2f} m, RMSE heading {m.rmse_psi_deg:.1f} deg"
    )
    return 0
