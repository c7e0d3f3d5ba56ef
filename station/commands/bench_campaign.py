"""`rgblimp bench-campaign`: the campaign's speed on 1 process, N local workers and a local Dask
cluster, in one run (station/experiments/campaign_bench.py). Defaults: the paper's protocol at full
size (180 flights), on 1 and 2 local workers and a Dask cluster of 2.

JSON (`--json`): {"flights", "runs": [{"executor", "workers", "elapsed_s", "flights_per_s",
"speedup_vs_first", "same_rows"}], "cluster_start_s", "cpus"}.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from station.common.errors import UserError
from station.experiments import campaign as c
from station.experiments.campaign_bench import bench
from station.experiments.executors import default_jobs
from station.flight import catalogue


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "bench-campaign", help="time one campaign on 1 process, local workers and a Dask cluster"
    )
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.add_argument("--trials", type=int, default=c.TRIALS, help="trials per cell (%(default)s)")
    p.add_argument("--controllers", default=",".join(c.CONTROLLERS), help="(%(default)s)")
    p.add_argument("--jobs", default="1,2", help="local worker counts to time (%(default)s)")
    p.add_argument(
        "--dask-workers", type=int, default=2, help="a local Dask cluster of N (0: none; 2)"
    )
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    controllers = catalogue.parse_names(args.controllers, "--controllers")
    try:
        jobs = [int(j) for j in args.jobs.split(",") if j.strip()]
    except ValueError:
        jobs = []
    if not jobs or min(jobs) < 1:
        raise UserError(f"--jobs {args.jobs!r}: expected worker counts like 1,2")
    if args.trials < 1 or args.dask_workers < 0:
        raise UserError("--trials must be at least 1 and --dask-workers at least 0")
    specs = c.plan(controllers, c.WINDS, args.trials, 0)
    report = bench(specs, jobs, args.dask_workers) | {"cpus": default_jobs()}
    if args.json:
        json.dump(report, sys.stdout)
        sys.stdout.write("\n")
        return 0
    print(f"{report['flights']} flights on a machine with {report['cpus']} cores")
    print("| executor | elapsed (s) | flights/s | speed-up vs first | same rows |")
    print("|---|---|---|---|---|")
    for r in report["runs"]:
        print(
            f"| {r['executor']} | {r['elapsed_s']:.1f} | {r['flights_per_s']:.2f} "
            f"| {r['speedup_vs_first']:.2f} | {'yes' if r['same_rows'] else 'NO'} |"
        )
    if report["cluster_start_s"] is not None:
        print(f"(the Dask cluster took {report['cluster_start_s']:.1f} s to start, not counted)")
    return 0
