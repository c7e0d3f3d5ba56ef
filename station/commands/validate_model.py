"""`rgblimp validate-model DIR`: replay recorded flights through the plant and compare them."""

from __future__ import annotations

import argparse
import json

from station.commands.recorded import add_flight_arguments
from station.experiments.validation import METRICS, validate_directory
from station.params.vehicle import load_vehicle

_LABELS = {"speed_mps": "speed m/s", "pitch_deg": "pitch deg", "turn_rate_dps": "turn deg/s"}


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "validate-model",
        help="replay recorded flights (CSV) through the plant; compare steady speed, pitch, turn",
        description=(
            "Simulates each flight CSV in DIR from its first recorded state with its recorded "
            "inputs (ideal actuators, no wind, 60 Hz) and compares the steady state (last half "
            "of the flight) of the data and the simulation."
        ),
    )
    add_flight_arguments(p, "flight CSV files", limit=False)
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(run=run)


def _mark(ok: bool) -> str:
    return " " if ok else "*"


def _table(report: dict) -> str:
    head = f"{'file':<16}" + "".join(f"{_LABELS[m]:>26}" for m in METRICS)
    sub = f"{'':<16}" + "".join(f"{'data':>9}{'sim':>8}{'err':>9}" for _ in METRICS)
    lines = [head, sub]
    for f in report["flights"]:
        e, w = f["errors"], f["within"]
        cells = (
            (f["data"]["speed_mps"], f["sim"]["speed_mps"], f"{e['speed_rel']:+.1%}", w["speed"]),
            (f["data"]["pitch_deg"], f["sim"]["pitch_deg"], f"{e['pitch_deg']:+.2f}", w["pitch"]),
            (
                f["data"]["turn_rate_dps"],
                f["sim"]["turn_rate_dps"],
                f"{e['turn_rate_dps']:+.2f}",
                w["turn_rate"],
            ),
        )
        lines.append(
            f"{f['file']:<16}"
            + "".join(f"{d:>9.3f}{s:>8.3f}{err:>8}{_mark(ok)}" for d, s, err, ok in cells)
        )
    s = report["summary"]
    n, within = s["n"], s["within"]
    mean, worst = s["mean_abs_error"], s["max_abs_error"]
    interval = s["sample_interval_s"]
    lines += [
        "(* = outside the target; steady state = last half of each flight)",
        f"flights: {n}; all three targets met: {s['all_within']}/{n}",
        f"speed within 15 %:      {within['speed']}/{n}   mean |err| {mean['speed_rel']:.1%}, "
        f"max {worst['speed_rel']:.1%}",
        f"pitch within 2 deg:     {within['pitch']}/{n}   mean |err| {mean['pitch_deg']:.2f} deg, "
        f"max {worst['pitch_deg']:.2f} deg",
        f"turn within 20 %/2 dps: {within['turn_rate']}/{n}   mean |err| "
        f"{mean['turn_rate_dps']:.2f} deg/s, max {worst['turn_rate_dps']:.2f} deg/s",
        f"sample interval from p and R*v_b: {interval['min'] * 1e3:.2f}-"
        f"{interval['max'] * 1e3:.2f} ms (simulated at 60 Hz, 16.67 ms)",
    ]
    clamped = [f["file"] for f in report["flights"] if f["inputs_outside_limits"]]
    if clamped:
        lines.append(
            "inputs outside the vehicle's limits (replayed as recorded): " + ", ".join(clamped)
        )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    params = load_vehicle(args.vehicle)
    report = validate_directory(params, args.directory)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(_table(report))
    return 0
