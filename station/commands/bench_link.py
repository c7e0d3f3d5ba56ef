"""`rgblimp bench-link`: codec throughput and one-way setpoint latency over UDP and Zenoh.

What is measured and how, and the JSON's keys: station/experiments/link_bench.py.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from station.experiments.link_bench import TRANSPORTS, link_bench


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("bench-link", help="codec rate and one-way link latency on loopback")
    p.add_argument("--count", type=int, default=2000, help="latency samples per transport")
    p.add_argument("--warmup", type=int, default=50, help="frames sent first and not counted")
    p.add_argument("--interval-us", type=int, default=500, help="pacing between frames")
    p.add_argument(
        "--rounds", type=int, default=5, help="each transport's frames are sent in this many runs"
    )
    p.add_argument(
        "--pin", action="store_true", help="receiving process on one CPU (see the module docstring)"
    )
    p.add_argument(
        "--udp-receiver",
        choices=("caller", "thread"),
        default="caller",
        help="who reads the UDP link's socket (see the module docstring and comms.link)",
    )
    p.add_argument(
        "--codec",
        choices=("auto", "python"),
        default="auto",
        help="auto: the C fast path where it is built (as the station runs); python: without it",
    )
    p.add_argument(
        "--zenoh-params",
        default="",
        metavar="K=V&...",
        help="extra zenoh:// URI parameters for both ends, e.g. lowlatency=1 (see comms.uri)",
    )
    p.add_argument("--json", action="store_true", help="one JSON document on stdout")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    report = link_bench(args)
    if args.json:
        print(json.dumps(report))
    else:
        _print_table(report)
    return 0


def _print_table(report: dict[str, Any]) -> None:
    def cell(value: float | None) -> str:
        return "-" if value is None else f"{value:9.1f}"

    print(f"signed Setpoint frame: {report['frame_bytes']} bytes")
    print(f"encode {report['encode_per_s']:12,.0f} frames/s")
    print(f"decode {report['decode_per_s']:12,.0f} frames/s")
    print(
        f"one encode / decode at the pacing below: {report['encode_paced_p50_us']:.1f} / "
        f"{report['decode_paced_p50_us']:.1f} us p50"
    )
    print(
        f"one-way latency on loopback, one frame every {report['interval_us']} us, "
        f"{report['rounds']} rounds per transport"
        f"{', receiver pinned' if report['pinned'] else ''}, "
        f"UDP link read by the {report['udp_receiver']}, {report['codec']} codec:"
    )
    print(
        f"{'transport':10} {'p50 us':>9} {'p99 us':>9} {'mean us':>9} {'max us':>9} {'n':>6} lost"
    )
    for transport in TRANSPORTS:
        row = report[transport]
        print(
            f"{transport:10} {cell(row['p50_us'])} {cell(row['p99_us'])} {cell(row['mean_us'])} "
            f"{cell(row['max_us'])} {row['n']:6d} {row['lost']}"
        )
    for transport in ("udp", "zenoh"):
        added = report.get(f"{transport}_added_p50_us")
        if added is not None:
            ratio = report[f"{transport}_p50_ratio"]
            print(f"{transport} adds {added:.1f} us p50 over raw UDP ({ratio:.2f} x raw)")
    start, end = report["loadavg_start"], report["loadavg_end"]
    print(
        f"load average (1/5/15 min) {start[0]:.2f}/{start[1]:.2f}/{start[2]:.2f} before, "
        f"{end[0]:.2f}/{end[1]:.2f}/{end[2]:.2f} after, {report['cpus']} CPUs"
    )
