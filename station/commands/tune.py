"""`rgblimp tune`: fly many MPC configurations in a wind and show what they trade.

Uses station/experiments/tuning.py. Prints the Pareto front of final |y| against max |ψ| (each
configuration judged by its worst flight over `--seeds`), the paper's configuration beside it,
and the configurations that meet the target, if any. Each lockstep flight of the fast MHE-MPC
takes about a second per process.

JSON (`--json`): {"vehicle", "wind", "seeds", "configurations", "target": {"final_abs_y_m",
"max_abs_psi_deg"}, "paper": O, "front": [O], "meeting_target": [O], "failed": n} with
O = {"index", "overrides", "final_abs_y_m", "max_abs_psi_deg", "min_altitude_m",
"max_altitude_m", "exit_reasons", "error"}; `overrides` are station.problems.ocp.MpcSettings fields.

Where the configurations fly: `--jobs N` local processes (all cores by default) or the workers of
a Dask cluster (`--scheduler tcp://HOST:8786`; station/experiments/executors.py).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from station.commands.arguments import seed_list
from station.commands.winds import FILE_HELP, check_wind
from station.common.errors import UserError
from station.experiments.executors import Executor, default_jobs
from station.experiments.tuning import Outcome, pareto_front, search
from station.params.vehicle import load_vehicle


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "tune", help="random search over the MPC's settings in a wind: the |y|-|ψ| trade-off"
    )
    p.add_argument("--wind", default="crosswind-1.0", help="a wind scenario (crosswind-1.0)")
    p.add_argument("--wind-file", default=None, metavar="F", help=FILE_HELP + " (for --wind)")
    p.add_argument("--vehicle", default="rgblimp-q")
    p.add_argument(
        "--configurations", type=int, default=200, help="how many, the paper's first (200)"
    )
    p.add_argument("--search-seed", type=int, default=0, help="seeds the random configurations")
    p.add_argument(
        "--seeds", default="0", help="turbulence seeds each configuration flies, e.g. 0,1,2 (0)"
    )
    p.add_argument("--target-y-m", type=float, default=0.35, help="final |y| limit (0.35)")
    p.add_argument("--psi-max-deg", type=float, default=5.0, help="max |ψ| limit (5)")
    p.add_argument("--jobs", type=int, default=default_jobs(), help="processes (all CPUs)")
    p.add_argument(
        "--scheduler", default=None, metavar="tcp://HOST:8786", help="fly on a Dask cluster"
    )
    p.add_argument("--json", action="store_true", help="one JSON document on stdout")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    if args.configurations < 1:
        raise UserError("tune: --configurations must be at least 1 (the paper's)")
    if not (args.target_y_m > 0 and args.psi_max_deg > 0):
        raise UserError("tune: --target-y-m and --psi-max-deg must be positive")
    seeds = seed_list(args.seeds)
    args.wind = check_wind("--wind-file", args.wind_file) if args.wind_file else args.wind
    args.wind = check_wind("--wind", args.wind)
    executor = Executor(jobs=args.jobs, scheduler=args.scheduler)
    load_vehicle(args.vehicle)  # a UserError naming the file if it does not load
    print(
        f"tune: flying {args.configurations} configurations x {len(seeds)} seeds in "
        f"{args.wind} on {executor.name}",
        file=sys.stderr,
    )
    outcomes = search(
        args.configurations, args.search_seed, args.vehicle, args.wind, seeds, executor
    )
    meeting = [o for o in outcomes if o.meets(args.target_y_m, args.psi_max_deg)]
    front = pareto_front(outcomes)
    report = {
        "vehicle": args.vehicle,
        "wind": args.wind,
        "seeds": seeds,
        "configurations": len(outcomes),
        "target": {"final_abs_y_m": args.target_y_m, "max_abs_psi_deg": args.psi_max_deg},
        "paper": outcomes[0].as_dict(),
        "front": [o.as_dict() for o in front],
        "meeting_target": [o.as_dict() for o in meeting],
        "failed": sum(o.error is not None for o in outcomes),
    }
    if args.json:
        print(json.dumps(report))
    else:
        _print(report, outcomes[0], front, meeting)
    return 0


def _row(o: Outcome) -> str:
    return (
        f"#{o.index:<4d} final |y| {o.final_abs_y_m:6.3f} m  max |ψ| {o.max_abs_psi_deg:5.1f}°  "
        f"altitude {o.min_altitude_m:.2f}-{o.max_altitude_m:.2f} m"
    )


def _print(report: dict, paper: Outcome, front: list[Outcome], meeting: list[Outcome]) -> None:
    target = report["target"]
    print(f"{report['configurations']} configurations in {report['wind']}, seeds {report['seeds']}")
    print(f"paper:  {_row(paper)}")
    print("Pareto front (no configuration is better on both):")
    for o in front:
        print(f"  {_row(o)}")
    print(
        f"meeting final |y| < {target['final_abs_y_m']} m and max |ψ| < "
        f"{target['max_abs_psi_deg']}°: {len(meeting)}"
        + (f" (first: #{meeting[0].index} {json.dumps(meeting[0].overrides)})" if meeting else "")
    )
    if report["failed"]:
        print(f"{report['failed']} configurations could not be flown (see --json)")
