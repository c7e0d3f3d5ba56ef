"""`rgblimp compare`: the paper's closed-loop comparison, in lockstep on the simulated plant.

Flies each controller (any name of station/flight/catalogue.py: open-loop, pid, mhe-mpc, ...;
station/experiments/compare.py) in each wind scenario (default calm, headwind-1.0, crosswind-1.0) in
the paper's 6 m arena, same seeds for all, and prints per flight: final y, RMSE of y and ψ, cRMSE of
y, max |ψ| under control, the closed-loop cost (station/flight/metrics.py) and why the flight ended.
With `--trials N` each cell is the mean over seeds 0..N−1.

JSON (`--json`): {"flights": [{"controller", "wind", "trials", "metrics": {...}, "exit_reasons"}]}
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from station.commands.winds import FILE_HELP, selected_winds
from station.common.errors import UserError
from station.experiments.compare import compare
from station.flight import catalogue
from station.params.vehicle import load_vehicle

DEFAULT_WINDS = "calm,headwind-1.0,crosswind-1.0"


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("compare", help="fly open loop, PID and MHE-MPC in the paper's winds")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.add_argument(
        "--controllers",
        default="open-loop,pid,mhe-mpc-fast",
        help=f"comma-separated, from {', '.join(catalogue.NAMES)} (default %(default)s)",
    )
    p.add_argument("--winds", default=DEFAULT_WINDS, help="comma-separated scenarios")
    p.add_argument("--wind-file", action="append", default=[], metavar="F",
                   help=FILE_HELP + "; flown instead of --winds (repeat for several)")  # fmt: skip
    p.add_argument("--trials", type=int, default=1, help="seeds per cell (default 1)")
    p.add_argument("--time-limit", type=float, default=20.0, help="s per flight (default 20)")
    p.add_argument("--vehicle", default="rgblimp-q")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    controllers = catalogue.parse_names(args.controllers, "--controllers")
    winds = selected_winds(args.winds, args.wind_file)
    if args.trials < 1:
        raise UserError(f"--trials must be at least 1, got {args.trials}")
    params = load_vehicle(args.vehicle)
    flights = compare(params, controllers, winds, args.trials, args.time_limit)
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
