"""`rgblimp wrong-map`: a wind map learned in one wind, flown in others, against no map.

Uses station/experiments/wrong_map.py (its docstring has the JSON): for each campaign seed the
map is learned as `rgblimp campaign --learn` learns it (`--learn` flights of `mhe-mpc-map` in
`--map-wind`), or is that wind's true mean (`--oracle`); then each wind flown (`--winds`,
`--wind-file`: the fan off, the fan moved; the map's own wind is added for comparison) is flown
by `mhe-mpc-map` with the map and by `mhe-mpc-track` without, the campaign's trials 0 to
`--trials` − 1. Per wind: the mean final |y| and RMSE y of both, their ratio, and whether the
target holds (a wrong map no worse than no map by more than 10 %).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from station.commands.arguments import seed_list
from station.commands.winds import FILE_HELP, HELP, check_wind
from station.common.errors import UserError
from station.experiments.wrong_map import measure, print_report


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "wrong-map", help="a wind map learned in one wind flown in others, against no map"
    )
    p.add_argument("--map-wind", default="crosswind-1.0", help="the map's wind: " + HELP)
    p.add_argument(
        "--learn", type=int, default=5, metavar="N", help="learning flights per seed (5)"
    )
    p.add_argument("--oracle", action="store_true", help="the map's true mean wind instead")
    p.add_argument("--winds", default="calm", help="comma-separated winds flown (calm)")
    p.add_argument(
        "--wind-file", action="append", default=[], metavar="F", help=FILE_HELP + ", flown too"
    )
    p.add_argument("--trials", type=int, default=5, help="trials per wind and seed (5)")
    p.add_argument("--seeds", default="0,1,2,3,4", help="campaign seeds (0,1,2,3,4)")
    p.add_argument("--jobs", type=int, default=2, help="processes, a seed each (2)")
    p.add_argument("--json", action="store_true", help="one JSON document on stdout")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    if args.trials < 1 or args.learn < 1 or args.jobs < 1:
        raise UserError("--trials, --learn and --jobs must be at least 1")
    seeds = seed_list(args.seeds)
    map_wind = check_wind("--map-wind", args.map_wind)
    winds = [check_wind("--winds", w) for w in args.winds.split(",") if w.strip()]
    winds += [check_wind("--wind-file", f) for f in args.wind_file]
    if not winds:
        raise UserError("give a wind to fly (--winds or --wind-file)")
    report = measure(map_wind, args.learn, args.oracle, winds, args.trials, seeds, args.jobs)
    if args.json:
        json.dump(report, sys.stdout)
        sys.stdout.write("\n")
    else:
        print_report(report)
    return 0
