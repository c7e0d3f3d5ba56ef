"""`rgblimp estimate-flights DIR`: the station's MHE over recorded flights in still air."""

from __future__ import annotations

import argparse
import json

import numpy as np

from station.commands.recorded import add_flight_arguments, check_limit
from station.experiments.flight_estimation import estimate_directory
from station.params.vehicle import load_vehicle


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "estimate-flights",
        help="run the station's MHE over recorded flights (CSV); phantom wind, velocity RMSE",
        description=(
            "Feeds each flight CSV in DIR to the station's fast MHE (25 ms ticks, the pose "
            "interpolated from the 60 Hz record, the recorded thrusts and gondola position as "
            "the known inputs) and reports the wind it estimates (the air was still: that wind "
            "is model error) and its body velocity against the recorded one."
        ),
    )
    add_flight_arguments(p, "flight CSV files")
    p.add_argument(
        "--simulated",
        action="store_true",
        help="replace each flight by the plant's replay of it (same start and inputs): the "
        "wind then seen is the estimator's own floor",
    )
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(run=run)


def _table(report: dict) -> str:
    lines = [
        f"vehicle {report['vehicle']}, estimator {report['estimator']}, data {report['data']}",
        f"{'file':<16}{'wind mean':>10}{'wind p95':>10}{'body wind x,y,z m/s':>24}"
        f"{'v RMSE':>9}{'fail':>6}",
    ]
    for f in report["flights"]:
        wb = ",".join(f"{v:+.3f}" for v in f["wind_body_mean_mps"])
        lines.append(
            f"{f['file']:<16}{f['wind_mean_mps']:>10.3f}{f['wind_p95_mps']:>10.3f}{wb:>24}"
            f"{f['velocity_rmse_mps']:>9.3f}{f['failures']:>6}"
        )
    s = report["summary"]
    for label, block in (("all", s), *s["by_kind"].items()):
        if not block["n"]:
            continue
        wb = ", ".join(f"{v:+.3f}" for v in block["wind_body_mean_mps"])
        lines.append(
            f"{label:>8} ({block['n']}): wind mean {block['wind_mean_mps']:.3f} m/s, p95 up to "
            f"{block['wind_p95_mps_max']:.3f}; mean body wind ({wb}) m/s; velocity RMSE "
            f"{block['velocity_rmse_mps']:.3f} m/s (max {block['velocity_rmse_mps_max']:.3f}); "
            f"failures {block['failures']}"
        )
    lines.append(f"(figures {s['judged']}; the air was still: every wind is model error)")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    check_limit(args.limit)
    params = load_vehicle(args.vehicle)
    with np.errstate(over="ignore", invalid="ignore"):  # rejected line-search trials overflow
        report = estimate_directory(
            params, args.directory, limit=args.limit, simulated=args.simulated
        )
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(_table(report))
    return 0
