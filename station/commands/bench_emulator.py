"""`rgblimp bench-emulator`: does the emulator keep up with the control loop, and at what CPU
cost? What is measured, and the JSON's figures: station/experiments/emulator_bench.py."""

from __future__ import annotations

import argparse
import json

from station.common.errors import UserError
from station.experiments.emulator_bench import emulator_bench


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "bench-emulator", help="CPU use and rates of the device emulator under a 40 Hz client"
    )
    p.add_argument("--duration", type=float, default=20.0, help="measured window, s (default 20)")
    p.add_argument("--idle", type=float, default=3.0, help="idle baseline window, s (default 3)")
    p.add_argument(
        "--transport", choices=("udp", "zenoh"), default="udp", help="device link (default udp)"
    )
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    if not (args.duration > 0 and args.idle > 0):
        raise UserError(f"--duration and --idle must be positive, got {args.duration}, {args.idle}")
    figures = emulator_bench(args.transport, args.duration, args.idle)
    if args.json:
        print(json.dumps(figures))
    else:
        for name, value in figures.items():
            print(f"{name:28s} {value}")
    return 0
