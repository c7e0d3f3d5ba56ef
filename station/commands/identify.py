"""`rgblimp identify DIR --vehicle NAME --out FILE.toml`: fit a vehicle to recorded flights."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from station.commands.recorded import add_flight_arguments, check_limit
from station.common.errors import UserError
from station.experiments.identification import DEFAULT_PARAMETERS, PARAMETERS
from station.experiments.identify_report import identify
from station.params.vehicle import load_vehicle


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "identify",
        help="fit a vehicle's uncertain parameters to recorded flights; write a vehicle file",
        description=(
            "Fits the aerodynamic coefficients (and, from flight logs with applied values, the "
            "actuators' time constants) of the vehicle to the flights in DIR (the dataset's "
            "CSVs and/or MCAP flight logs), on one half of them, writes the identified vehicle "
            "to FILE.toml (loadable by --vehicle FILE.toml) and judges the nominal and the "
            "identified vehicle on every flight, the held-out half apart."
        ),
    )
    add_flight_arguments(p, ".csv flights and .mcap flight logs")
    p.add_argument("--out", type=Path, required=True, metavar="FILE.toml", help="vehicle to write")
    p.add_argument(
        "--parameters",
        default=",".join(DEFAULT_PARAMETERS),
        help=f"comma-separated, of: {', '.join(PARAMETERS)} (default: all)",
    )
    p.add_argument(
        "--split",
        choices=("alternate", "none"),
        default="alternate",
        help="alternate: every second flight of each group of identical inputs held out "
        "(default); none: fit on all",
    )
    p.add_argument(
        "--max-evaluations", type=int, default=20, help="the optimiser's budget (default 20)"
    )
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(run=run)


def _table(report: dict) -> str:
    lines = [f"vehicle {report['vehicle']} -> {report['out']}", f"optimiser: {report['optimiser']}"]
    fit = report["fit"]
    lines.append(
        f"fit: cost {fit['cost_nominal']:.3f} -> {fit['cost']:.3f} in {fit['evaluations']} "
        f"evaluations, {fit['seconds']:.0f} s ({fit['status']})"
    )
    lines.append(f"{'parameter':<44}{'nominal':>11}{'identified':>12}{'± s.e.':>10}")
    for p in report["parameters"]:
        lines.append(
            f"{p['label']:<44}{p['nominal']:>11.5f}{p['identified']:>12.5f}"
            f"{p['standard_error']:>10.5f}"
        )
    act = report["actuators"]
    if act["identified"]:
        lines.append(
            "actuators: "
            + ", ".join(f"{k} {act['nominal'][k]:.3g} -> {v:.3g}" for k, v in act["values"].items())
            + (
                f" (not excited, kept: {', '.join(act['not_excited'])})"
                if act["not_excited"]
                else ""
            )
        )
    else:
        lines.append(f"actuators: not identified ({act['reason']})")
    split = report["split"]
    lines.append(f"split {split['rule']}: held out {', '.join(split['held_out']) or 'none'}")
    lines.append(
        f"{'flights':<10}{'model':<12}{'straight bias':>14}{'|turn err|':>11}{'spiral |err|':>13}"
        f"{'speed max':>10}{'pitch max':>10}"
    )
    for subset, block in report["summary"].items():
        for model, b in block.items():
            bias = b.get("straight_turn_bias_dps", float("nan"))
            straight = b.get("straight_mean_abs_turn_error_dps", float("nan"))
            spiral = b.get("spiral_mean_abs_turn_error_dps", float("nan"))
            lines.append(
                f"{subset:<10}{model:<12}{bias:>+11.2f} dps{straight:>8.2f} dps{spiral:>9.2f} dps"
                f"{b['speed_max_abs_rel_error']:>9.1%}{b['pitch_max_abs_error_deg']:>7.2f} deg"
            )
    for g in report["groups"]:
        lines.append(
            f"group {g['inputs']}: data {g['data_turn_mean_dps']:+.2f} dps (spread "
            f"{g['data_turn_spread_dps']:.2f}), nominal {g['nominal_turn_mean_dps']:+.2f}, "
            f"identified {g['identified_turn_mean_dps']:+.2f}"
        )
    for subset, checks in report["targets"].items():
        lines.append(f"targets ({subset}): " + ", ".join(f"{k} {v}" for k, v in checks.items()))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    if args.max_evaluations < 1:
        raise UserError(f"--max-evaluations must be at least 1, got {args.max_evaluations}")
    check_limit(args.limit)
    names = [n.strip() for n in args.parameters.split(",") if n.strip()]
    unknown = [n for n in names if n not in PARAMETERS]
    if not names or unknown:
        what = f"unknown {unknown[0]!r}" if unknown else "none given"
        raise UserError(f"--parameters: {what} (known: {', '.join(PARAMETERS)})")
    params = load_vehicle(args.vehicle)
    command = f"rgblimp identify {args.directory} --vehicle {args.vehicle}"
    with np.errstate(over="ignore", invalid="ignore"):
        report = identify(
            params,
            args.directory,
            args.out,
            names,
            args.split,
            args.max_evaluations,
            args.limit,
            command,
        )
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(_table(report))
    return 0
