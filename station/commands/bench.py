"""`rgblimp bench`: one closed-loop lockstep flight per solver back end, timed, in one process
(station/experiments/bench.py flies them).

Each back end flies the same flight (same plant, wind, seed and mocap noise) with its MHE and its
MPC; the command reports the solve times the solvers give in their statistics (p50, p90, p99 and
max, ms), the mean iterations and the failures, for the MHE, the MPC and both together per tick,
and the closed-loop cost (station/flight/metrics.py) and final |y| of each flight. Back end
"pid" (pose filter + PID) is accepted too, as a baseline that needs no solver.

The paper's arena is 6 m long and the vehicle flies ≈ 1 m/s, so a long flight (60 s by default)
uses a virtual arena: no end in x, and the wind pattern of the scenario repeats every 6 m (the
default crosswind-1.0 is crossed ten times in 60 s). The |y| ≥ 2 m limit stays; a flight that
hits it ends early and says so (`exit_reason`). The do-mpc reference is far slower per tick than
the fast back end, with outliers far longer still, so its 60 s flight takes a long time;
`--duration 10` gives the fast/reference ratios sooner (docs/experiments.md, Solver back ends).

JSON (`--json`, one document; keys may be added, never renamed):
    {"reference": NAME, "fast": NAME,
     "backends": {NAME: {"mhe": S, "mpc": S, "total": S,
                         "closed_loop_cost": x, "final_abs_y_m": x, ...}}, ...}
    S = {"p50_ms", "p90_ms", "p99_ms", "max_ms", "iterations_mean", "failures", ...}
    "ratio_over_fast": {NAME: {"p50_ms": x, "p99_ms": x}} (per tick, MHE + MPC; with "fast")
Back ends "track" and "map" fly mhe-mpc-track and mhe-mpc-map, the latter with the flight's
true mean wind as its map (station/experiments/oracle_map.py).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from typing import Any

from station.commands.winds import FILE_HELP, check_wind
from station.common.errors import UserError
from station.experiments.bench import FAST, REFERENCE, bench
from station.flight.catalogue import BACKENDS
from station.params.arena import paper_arena
from station.params.vehicle import load_vehicle
from station.simulation.lockstep import FlightSettings

QUICK_DURATION_S = 1.5
"""--quick: the 1 s take-off and 0.5 s (20 ticks) of MHE-MPC control."""


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "bench", help="time the MHE and MPC back ends in a closed-loop flight"
    )
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.add_argument("--duration", type=float, default=60.0, help="flight length, s (default 60)")
    p.add_argument(
        "--wind",
        default="crosswind-1.0",
        help="wind scenario, repeated every 6 m (default %(default)s)",
    )
    p.add_argument("--wind-file", default=None, metavar="F", help=FILE_HELP + " (for --wind)")
    p.add_argument(
        "--backends",
        default=f"{REFERENCE},{FAST}",
        help=f"comma-separated back ends: {', '.join(BACKENDS)} (default %(default)s)",
    )
    p.add_argument(
        "--quick", action="store_true", help=f"a {QUICK_DURATION_S:g} s flight (smoke test)"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--vehicle", default="rgblimp-q")
    p.add_argument("--cpu", type=int, default=None, help="pin the process to this CPU core")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    backends = [b.strip() for b in args.backends.split(",") if b.strip()]
    if not backends:
        raise UserError("--backends: give at least one back end")
    for backend in backends:
        if backend not in BACKENDS:
            raise UserError(
                f"--backends: unknown back end {backend!r} (expected {', '.join(BACKENDS)})"
            )
    duration = QUICK_DURATION_S if args.quick else args.duration
    if not duration > 0:
        raise UserError(f"--duration must be positive, got {duration}")
    if args.cpu is not None:
        try:
            os.sched_setaffinity(0, {args.cpu})
        except (OSError, ValueError) as exc:
            raise UserError(f"--cpu {args.cpu}: cannot pin to that core ({exc})") from None
    params = load_vehicle(args.vehicle)
    if args.wind_file is not None:
        args.wind = check_wind("--wind-file", args.wind_file)
    args.wind = check_wind("--wind", args.wind)
    flight = FlightSettings(
        wind=args.wind,
        wind_repeat_m=paper_arena().limits.length_m,
        arena_length_m=math.inf,
        time_limit_s=duration,
        seed=args.seed,
    )
    report = bench(backends, params, flight)
    if args.json:
        json.dump(report, sys.stdout)
        sys.stdout.write("\n")
    else:
        _print_table(report)
    return 0


def _print_table(report: dict[str, Any]) -> None:
    flight = report["flight"]
    print(f"flight: {flight['duration_s']:g} s, wind {flight['wind']}, seed {flight['seed']}")
    columns = ("p50", "p90", "p99", "max", "iter", "fail")
    print(f"{'backend':8s} {'part':5s} " + " ".join(f"{c:>8s}" for c in columns), "(ms)")
    for name, entry in report["backends"].items():
        for part in ("mhe", "mpc", "total"):
            s = entry[part]
            print(
                f"{name:8s} {part:5s} {s['p50_ms']:8.3f} {s['p90_ms']:8.3f} {s['p99_ms']:8.3f} "
                f"{s['max_ms']:8.3f} {s['iterations_mean']:8.2f} {s['failures']:8d}"
            )
        print(
            f"{name:8s} closed-loop cost {entry['closed_loop_cost']:.2f}, "
            f"final |y| {entry['final_abs_y_m']:.3f} m, {entry['exit_reason']} "
            f"after {entry['flight_s']:.2f} s"
        )
