"""`rgblimp bench-abort`: how fast an operator's Abort takes effect, from the click in a real
(headless) browser to the device's Ack and to ABORTED drawn in the page. What is measured:
station/experiments/abort_bench.py."""

from __future__ import annotations

import argparse
import json

from station.common.errors import UserError
from station.experiments.abort_bench import abort_bench


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "bench-abort",
        help="Abort click -> device Ack and -> ABORTED drawn, in headless Chromium (percentiles)",
    )
    p.add_argument("--trials", type=int, default=50, help="aborts to time (default 50)")
    p.add_argument(
        "--transport", choices=("udp", "zenoh"), default="udp", help="device link (default udp)"
    )
    p.add_argument("--chromium", metavar="PATH", help="the Chromium to drive (default: on PATH)")
    p.add_argument(
        "--rt-priority", type=int, default=None, metavar="N",
        help="run the station and the emulator under SCHED_FIFO at priority N (the browser"
        " stays ordinary; needs root, CAP_SYS_NICE or `ulimit -r N`)",
    )  # fmt: skip
    p.add_argument(
        "--dashboard-mode", choices=("process", "in-process"), default="process",
        help="the dashboard in its own process (the default, as `rgblimp fly` runs it) or in the"
        " station's (as before)",
    )  # fmt: skip
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    if args.trials < 1:
        raise UserError(f"--trials must be at least 1, got {args.trials}")

    def dashboard(runtime):
        from ui.dashboard import Dashboard
        from ui.dashboard_process import DashboardProcess

        kind = DashboardProcess if args.dashboard_mode == "process" else Dashboard
        board = kind(runtime, port=0)
        board.start()
        return board

    figures = abort_bench(
        dashboard, args.trials, args.transport, args.chromium, rt_priority=args.rt_priority
    )
    figures["dashboard_mode"] = args.dashboard_mode
    if args.json:
        print(json.dumps(figures))
    else:
        for name, value in figures.items():
            print(f"{name:22s} {value}")
    return 0
