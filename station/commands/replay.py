"""`rgblimp replay LOG.mcap`: the operator's dashboard over a recorded flight.

    rgblimp replay flight.mcap [--dashboard-port 8080] [--dashboard-host 127.0.0.1] [--speed 1] \\
        [--arena paper] [--vehicle rgblimp-q] [--wind NAME|FILE]

Serves the live dashboard (ui/dashboard.py: plots, 3D scene, instruments) from a flight log of
`rgblimp fly --log` or `rgblimp station --log`, with play, pause, a time slider and the speed in
place of the operator's controls (nothing is commanded): station/runtime/replay.py rebuilds the
station's snapshots from the log's records at the slider's time. It plays from the log's start
at `--speed` (log seconds per second) and pauses at its end. `--arena` and `--vehicle` draw the
arena and the vehicle's moving mass as flown (the defaults are `fly`'s), `--wind` the fans of
the wind flown (a log does not record it; none drawn without it). It serves until Ctrl-C
(exit 130) or SIGTERM (exit 0). A missing, unreadable, corrupt or non-flight file is refused
before anything is served (exit 2).
"""

from __future__ import annotations

import argparse
from typing import Any

from station.common.errors import UserError
from station.params.arena import load_arena
from station.params.vehicle import load_vehicle
from station.runtime.replay import LogReplay, load_recording


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "replay", help="the dashboard over a recorded flight log: play, pause, a time slider"
    )
    p.add_argument("log", help="an MCAP flight log (rgblimp fly/station --log)")
    p.add_argument(
        "--dashboard-port", type=int, default=8080, help="dashboard port (8080; 0 = any)"
    )
    p.add_argument(
        "--dashboard-host", default="127.0.0.1",
        help="address the dashboard binds (127.0.0.1; 0.0.0.0 exposes it to the network)",
    )  # fmt: skip
    p.add_argument("--speed", type=float, default=1.0, help="log seconds per second (1; up to 100)")
    p.add_argument("--arena", default="paper", metavar="NAME|FILE", help="the arena drawn (paper)")
    p.add_argument("--vehicle", default="rgblimp-q", help="the vehicle drawn (rgblimp-q)")
    p.add_argument(
        "--wind", default=None, metavar="NAME|FILE",
        help="the wind the log flew (a scenario or a wind file): its fans are drawn",
    )  # fmt: skip
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from station.commands.station import exit_code, wait_live
    from station.commands.winds import check_wind, drawn_fans
    from ui.dashboard import Dashboard

    if not 0 <= args.dashboard_port <= 65535:
        raise UserError(f"--dashboard-port {args.dashboard_port}: expected 0..65535")
    arena = load_arena(args.arena)
    params = load_vehicle(args.vehicle)
    fans = None if args.wind is None else drawn_fans(check_wind("--wind", args.wind), arena)
    replay = LogReplay(load_recording(args.log), speed=args.speed, params=params, fans=fans)
    dashboard = Dashboard(
        replay, host=args.dashboard_host, port=args.dashboard_port, arena=arena, replay=replay
    )
    dashboard.start()
    try:
        rec = replay.recording
        print(f"replay of {args.log}: log time {rec.start_s:.2f} to {rec.end_s:.2f} s,"
              f" {len(rec.flights)} flight(s)", flush=True)  # fmt: skip
        print(f"dashboard: {dashboard.url}", flush=True)
        replay.play()
        how = wait_live(lambda: False, None)
    finally:
        dashboard.stop()
    return exit_code(how, failed=False)
