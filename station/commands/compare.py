"""`rgblimp compare`: the paper's closed-loop comparison, in lockstep on the simulated plant.

Flies each controller (see station/flight/catalogue.py: open-loop, pid, mhe-mpc-fast, mhe-mpc-dompc)
in each wind scenario (default calm, headwind-1.0, crosswind-1.0) in the paper's 6 m arena, same
seeds for all, and prints per flight: final y, RMSE of y and ψ, cRMSE of y, max |ψ| under control,
the closed-loop cost (station/flight/metrics.py) and why the flight ended. With `--trials N` each
cell is the mean over seeds 0..N−1.

JSON (`--json`): {"flights": [{"controller", "wind", "trials", "metrics": {...}, "exit_reasons"}]}
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

import numpy as np

from sim_device.wind import WindScenarioError, parse_wind_scenario
from station.common.errors import UserError
from station.flight.catalogue import PAIRS, make_pair
from station.params.vehicle import load_vehicle
from station.simulation.lockstep import FlightSettings, run_flight

DEFAULT_WINDS = "calm,headwind-1.0,crosswind-1.0"


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("compare", help="fly open loop, PID and MHE-MPC in the paper's winds")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.add_argument(
        "--controllers",
        default="open-loop,pid,mhe-mpc-fast",
        help=f"comma-separated, from {', '.join(PAIRS)} (default %(default)s)",
    )
    p.add_argument("--winds", default=DEFAULT_WINDS, help="comma-separated scenarios")
    p.add_argument("--trials", type=int, default=1, help="seeds per cell (default 1)")
    p.add_argument("--time-limit", type=float, default=20.0, help="s per flight (default 20)")
    p.add_argument("--vehicle", default="rgblimp-q")
    p.set_defaults(run=run)


def _split(text: str, option: str) -> list[str]:
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        raise UserError(f"{option}: give at least one name")
    return items


def run(args: argparse.Namespace) -> int:
    controllers = _split(args.controllers, "--controllers")
    winds = _split(args.winds, "--winds")
    for name in controllers:
        if name not in PAIRS:
            raise UserError(f"--controllers: unknown {name!r} (known: {', '.join(PAIRS)})")
    for wind in winds:
        try:
            parse_wind_scenario(wind)
        except WindScenarioError as exc:
            raise UserError(f"--winds: {exc}") from None
    if args.trials < 1:
        raise UserError(f"--trials must be at least 1, got {args.trials}")
    params = load_vehicle(args.vehicle)
    flights = []
    for name in controllers:
        for wind in winds:
            runs = []
            for seed in range(args.trials):
                estimator, controller = make_pair(name, params)
                estimator.setup()
                controller.setup()
                settings = FlightSettings(wind=wind, seed=seed, time_limit_s=args.time_limit)
                runs.append(run_flight(params, estimator, controller, settings))
            keys = runs[0].metrics.as_dict().keys()
            mean = {k: float(np.mean([r.metrics.as_dict()[k] for r in runs])) for k in keys}
            flights.append(
                {
                    "controller": name,
                    "wind": wind,
                    "trials": args.trials,
                    "metrics": mean,
                    "exit_reasons": [r.exit_reason for r in runs],
                }
            )
    if args.json:
        json.dump({"flights": flights}, sys.stdout)
        sys.stdout.write("\n")
    else:
        _print_table(flights)
    return 0


def _print_table(flights: list[dict[str, Any]]) -> None:
    print(
        "| controller | wind | final y (m) | RMSE y (m) | RMSE ψ (°) | cRMSE y (m) | cRMSE ψ (°) "
        "| max abs ψ (°) | closed-loop cost | end |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for f in flights:
        m = f["metrics"]
        print(
            f"| {f['controller']} | {f['wind']} | {m['final_y_m']:+.3f} | {m['rmse_y_m']:.3f} "
            f"| {m['rmse_psi_deg']:.2f} | {m['crmse_y_m']:.1f} | {m['crmse_psi_deg']:.0f} "
            f"| {m['max_abs_psi_deg']:.1f} | {m['closed_loop_cost']:.0f} "
            f"| {', '.join(sorted(set(f['exit_reasons'])))} |"
        )
