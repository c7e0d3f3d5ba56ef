"""`rgblimp zenoh-router`: a Zenoh router in this process, for machines without ``zenohd``.

Several stations, vehicles and dashboards meet here: each opens its link with
``zenoh://tcp/ROUTER:7447?key=rgblimp/<id>&mode=client`` (see `comms.uri`). Runs until SIGINT or
SIGTERM (or `--duration`), then closes the session so the process exits promptly.
"""

from __future__ import annotations

import argparse
import json
import signal
import threading
import time

from comms import LinkOpenError
from comms.zenoh_link import open_router
from station.common.errors import UserError

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("zenoh-router", help="run a Zenoh router (no zenohd needed)")
    p.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help=f"endpoint to listen on, repeatable (default {DEFAULT_LISTEN}; "
        "tcp/0.0.0.0:7447 for other machines)",
    )
    p.add_argument(
        "--connect", action="append", default=[], metavar="ENDPOINT", help="another router"
    )
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    p.add_argument("--json", action="store_true", help='print {"listen": [...]} when ready')
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    listen = args.listen or [DEFAULT_LISTEN]
    if args.duration is not None and args.duration <= 0:
        raise UserError(f"--duration {args.duration}: expected a positive number of seconds")
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in _STOP_SIGNALS}
    try:
        session = open_router(listen, args.connect)
    except LinkOpenError as exc:
        raise UserError(str(exc)) from None
    try:
        if args.json:
            print(json.dumps({"listen": listen, "connect": args.connect}), flush=True)
        else:
            print(f"zenoh router listening on {', '.join(listen)} (Ctrl-C to stop)", flush=True)
        deadline = None if args.duration is None else time.monotonic() + args.duration
        while not stop.is_set():
            if deadline is not None and time.monotonic() >= deadline:
                break
            stop.wait(0.2)
    finally:
        session.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0


_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
