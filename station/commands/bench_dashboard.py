"""`rgblimp bench-dashboard`: does the control loop notice the dashboard with browsers connected,
and what does the dashboard cost? What is measured, and the JSON's figures:
station/experiments/dashboard_bench.py."""

from __future__ import annotations

import argparse
import json

from station.common.errors import UserError
from station.experiments.dashboard_bench import MODES, dashboard_bench


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "bench-dashboard",
        help="tick lateness without and with the dashboard and headless browsers; its CPU",
    )
    p.add_argument("--rounds", type=int, default=2, help="flights per condition (default 2)")
    p.add_argument("--duration", type=float, default=20.0, help="each flight, s (default 20)")
    p.add_argument("--browsers", type=int, default=2, help="Chromium pages open (default 2)")
    p.add_argument("--wind", default="crosswind-1.0", help="wind scenario (default crosswind-1.0)")
    p.add_argument("--controller", default="mhe-mpc", help="controller (default mhe-mpc)")
    p.add_argument(
        "--browser-nice", type=int, default=0,
        help="run the browsers at this niceness, 0..19 (default 0: as an operator would)",
    )  # fmt: skip
    p.add_argument(
        "--rt-priority", type=int, default=None, metavar="N",
        help="fly the station and the emulator under SCHED_FIFO at priority N, as"
        " `rgblimp fly --rt-priority N` does (needs root, CAP_SYS_NICE or `ulimit -r N`)",
    )  # fmt: skip
    p.add_argument(
        "--dashboard-mode", choices=(*MODES, "both"), default="process",
        help="the dashboard in its own process (process, the default: as `rgblimp fly` runs"
        " it), in the station's (in-process: as before), or both in each round, compared",
    )  # fmt: skip
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    p.set_defaults(run=run)


def _dashboard(mode: str):
    def make(runtime):
        from station.flight import catalogue
        from ui.dashboard import Dashboard
        from ui.dashboard_process import DashboardProcess

        kind = DashboardProcess if mode == "process" else Dashboard
        dashboard = kind(runtime, port=0, controllers=catalogue.OPERATOR_CHOICES)
        dashboard.start()
        return dashboard

    return make


def run(args: argparse.Namespace) -> int:
    if not (args.rounds >= 1 and args.duration > 0 and args.browsers >= 0):
        raise UserError("--rounds ≥ 1, --duration > 0 and --browsers ≥ 0, please")
    if not 0 <= args.browser_nice <= 19:
        raise UserError(f"--browser-nice {args.browser_nice}: expected 0..19")
    modes = MODES if args.dashboard_mode == "both" else (args.dashboard_mode,)
    figures = dashboard_bench(
        {mode: _dashboard(mode) for mode in modes}, rounds=args.rounds,
        duration_s=args.duration, browsers=args.browsers,
        wind=args.wind, controller=args.controller, browser_nice=args.browser_nice,
        rt_priority=args.rt_priority,
    )  # fmt: skip
    if args.json:
        print(json.dumps(figures))
    else:
        for name, value in figures.items():
            print(f"{name:30s} {value}")
    return 0
