"""`rgblimp device-emulator`: the emulated vehicle on the network, as the station sees the blimp.

    rgblimp device-emulator --listen udp://0.0.0.0:47000 --key blimp.key \\
        [--vehicle rgblimp-q] [--wind headwind-0.5] [--seed 0] [--realtime | --lockstep] \\
        [--mocap udp://0.0.0.0:0?peer=127.0.0.1:47100] [--truth URI] [--device-id 1] \\
        [--faults faults.toml | --loss-percent 5 --latency-ms 20 ... --reboot-at 4.0]

It speaks firmware_protocol over the device link exactly as the firmware does
(sim_device/firmware.py), flies the plant behind it, publishes the mocap stream
(sim_device/mocap_wire.py) and the ground truth (firmware_protocol/truth_wire.py) on their own
links. stdout carries JSON lines: first ``{"ready": true, "listen": URI, ...}`` once every link is
open (with the bound port when ``--listen`` asked for port 0), last ``{"stopped": true, ...}``
with counters. It runs on the wall clock unless ``--lockstep``; with it the lines in between
answer the lockstep protocol of sim_device/runner.py, read from stdin.
SIGINT and SIGTERM stop it cleanly, closing every link. This module is the composition root: it
may import sim_device and station.params.vehicle.

In real time stdin is otherwise unused, so a parent can hand it the key and its own lifetime:
``--key -`` reads the key file's text from stdin (firmware_protocol/keys.py: up to the line that
completes the key, so no key file ever touches the disk) and ``--exit-with-parent`` stops the
emulator, as SIGTERM would, once stdin reaches its end, which happens when the process holding
the pipe's other end ends, SIGKILL included (station/simulation/emulated_vehicle.py does both).
An emulator started by hand, without the flag, runs on whatever its stdin does.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import signal
import sys
from dataclasses import replace
from typing import Any

from comms import Link, LinkError, open_link
from firmware_protocol.keys import KeyFileError, load_key, read_key
from firmware_protocol.timing import TELEMETRY_PERIOD_MS
from sim_device.emulator import Emulator, LinkGate
from sim_device.faults import FaultConfig, LinkFaults, MocapFaults
from sim_device.firmware import FirmwareConfig
from sim_device.mocap import MocapEmulatorConfig
from sim_device.runner import InputEnd, run_lockstep, run_realtime
from sim_device.wind import WindScenarioError
from sim_device.world import World
from station.common.errors import UserError
from station.common.settings import load_toml
from station.params.arena import load_arena
from station.params.vehicle import load_vehicle
from station.runtime.priority import use_realtime_priority
from station.simulation.winds import wind_field

_LINK_FLAGS = {
    "loss_percent": "--loss-percent",
    "burst_frames": "--burst-frames",
    "latency_ms": "--latency-ms",
    "jitter_ms": "--jitter-ms",
    "duplicate_percent": "--duplicate-percent",
    "reorder_percent": "--reorder-percent",
}


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "device-emulator", help="run the emulated vehicle (firmware, plant, mocap) on a link"
    )
    p.add_argument(
        "--listen", required=True, metavar="URI", help="device link, e.g. udp://0.0.0.0:47000"
    )
    p.add_argument(
        "--key", required=True, metavar="FILE",
        help="the vehicle's protocol key file; - reads it from stdin (real time only)",
    )  # fmt: skip
    p.add_argument(
        "--exit-with-parent", action="store_true",
        help="stop when stdin ends: for a parent that holds the other end of a pipe, so the"
        " emulator never outlives it (real time only)",
    )  # fmt: skip
    p.add_argument(
        "--vehicle", default="rgblimp-q", help="vehicle name or TOML (default rgblimp-q)"
    )
    p.add_argument(
        "--arena", default="paper", metavar="NAME|FILE",
        help="the arena: the release height and where the fans stand (default paper)",
    )  # fmt: skip
    p.add_argument(
        "--wind",
        default=None,
        metavar="SCENARIO",
        help="wind scenario (default: the faults file's, else calm)",
    )
    p.add_argument("--seed", type=int, default=0, help="seeds wind turbulence, mocap noise, faults")
    mode = p.add_mutually_exclusive_group()
    # Both flags write `lockstep`, and argparse takes a shared dest's default from the first
    # flag added (store_false: True), so each names the default: real time. A lockstep emulator
    # started by hand or by a service quits at once, at the end of its stdin.
    mode.add_argument(
        "--realtime",
        dest="lockstep",
        action="store_false",
        default=False,
        help="run on the wall clock (default)",
    )
    mode.add_argument(
        "--lockstep",
        dest="lockstep",
        action="store_true",
        default=False,
        help="advance time only when told on stdin",
    )
    p.add_argument("--mocap", metavar="URI", help="publish the mocap stream (60 Hz) on this link")
    p.add_argument("--truth", metavar="URI", help="publish ground truth (100 Hz) on this link")
    p.add_argument("--device-id", type=int, default=1, help="device id and sender id, 1..255")
    p.add_argument(
        "--telemetry-hz",
        type=float,
        default=1000 / TELEMETRY_PERIOD_MS,
        help="telemetry rate (default %(default)g Hz, FIRMWARE.md)",
    )
    p.add_argument(
        "--faults", metavar="FILE", help="fault injection settings (TOML, see sim_device/faults.py)"
    )
    for name, flag in _LINK_FLAGS.items():
        p.add_argument(
            flag,
            type=float,
            dest=name,
            default=None,
            help=f"device link {name.replace('_', ' ')}, both directions",
        )
    p.add_argument(
        "--rt-priority",
        type=int,
        default=None,
        metavar="N",
        help="run the emulator under SCHED_FIFO at priority N, as the device runs on its own"
        " processor (Linux; needs root, CAP_SYS_NICE or `ulimit -r N`)",
    )
    p.add_argument(
        "--mocap-dropout-percent", type=float, default=None, help="share of mocap frames lost"
    )
    p.add_argument(
        "--reboot-at",
        type=float,
        action="append",
        default=None,
        metavar="S",
        help="reboot the device at S seconds (repeatable)",
    )
    p.set_defaults(run=run)  # fmt: skip


def fault_config(args: argparse.Namespace) -> FaultConfig:
    """The run's faults: the --faults file or the flags (not both), then --wind."""
    link_flags = {
        name: getattr(args, name) for name in _LINK_FLAGS if getattr(args, name) is not None
    }
    flagged = bool(link_flags) or args.mocap_dropout_percent is not None or args.reboot_at
    try:
        if args.faults:
            if flagged:
                raise UserError(f"--faults {args.faults} and fault flags both given; use one")
            faults = load_toml(FaultConfig, args.faults)
        else:
            faults = FaultConfig(
                uplink=LinkFaults(**link_flags),
                downlink=LinkFaults(**link_flags),
                mocap=MocapFaults(dropout_percent=args.mocap_dropout_percent or 0.0),
                reboot_at_s=tuple(args.reboot_at or ()),
            )
        if args.wind is not None:
            faults = replace(faults, wind=args.wind)
    except (ValueError, TypeError) as exc:
        where = f"--faults {args.faults}" if args.faults else "fault flags"
        raise UserError(f"{where}: {exc}") from None
    return faults


def _open(uri: str, what: str, **options: Any) -> Link:
    try:
        return open_link(uri, **options)
    except LinkError as exc:
        raise UserError(f"{what}: {exc}") from None


def _key(args: argparse.Namespace) -> bytes:
    """The key from --key FILE, or from stdin for --key - (real time only: lockstep's stdin
    carries its protocol)."""
    if args.lockstep and args.key == "-":
        raise UserError(
            "--key - needs the real-time emulator (--lockstep reads stdin); give a file"
        )
    if args.lockstep and args.exit_with_parent:
        raise UserError("--exit-with-parent: a --lockstep emulator already stops when stdin ends")
    try:
        return read_key(sys.stdin) if args.key == "-" else load_key(args.key)
    except KeyFileError as exc:
        raise UserError(f"--key: {exc}") from None


def run(args: argparse.Namespace) -> int:
    if args.rt_priority is not None:
        use_realtime_priority(args.rt_priority)  # before any thread starts: they inherit it
    key = _key(args)
    params = load_vehicle(args.vehicle)
    arena = load_arena(args.arena)
    faults = fault_config(args)
    try:
        wind = wind_field(faults.wind, args.seed, arena)
    except WindScenarioError as exc:
        raise UserError(f"wind: {exc}") from None
    if params.arm is None:
        raise UserError(
            f"--vehicle {args.vehicle}: the emulator drives vehicles with a moving-mass arm "
            "(Setpoint carries thrust_gf, delta_x_mm, delta_y_mm); try rgblimp-q"
        )
    try:
        firmware_config = FirmwareConfig(
            device_id=args.device_id,
            thrust_range_gf=params.arm.thrust_range_gf,
            delta_limit_mm=params.arm.delta_limit_mm,
            telemetry_period_us=round(1e6 / args.telemetry_hz) if args.telemetry_hz > 0 else 0,
        )
    except ValueError as exc:
        raise UserError(
            f"--device-id {args.device_id} / --telemetry-hz {args.telemetry_hz}: {exc}"
        ) from None
    m = faults.mocap
    mocap_config = MocapEmulatorConfig(
        latency_s=m.latency_ms / 1000,
        jitter_s=m.jitter_ms / 1000,
        dropout_probability=m.burst_start_probability,
        dropout_burst_frames=m.dropout_burst_frames,
    )
    north, east, down = faults.start_offset_ned_m
    world = World(
        params, wind=wind, mocap=mocap_config, seed=args.seed,
        start_altitude_m=arena.release.altitude_m - down, start_north_m=north,
        start_east_m=east, start_yaw_rad=math.radians(arena.release.heading_deg),
        battery_drop_v=faults.battery_drop_v,
    )  # fmt: skip

    stopping = []
    links: list[Link] = []
    previous = {
        s: signal.signal(s, lambda *_: stopping.append(1)) for s in (signal.SIGINT, signal.SIGTERM)
    }
    try:
        gate = LinkGate(key, firmware_config.device_id)
        device = _open(args.listen, "--listen", codec=gate, queue_size=256)
        links.append(device)
        mocap = _open(args.mocap, "--mocap") if args.mocap else None
        truth = _open(args.truth, "--truth") if args.truth else None
        links += [link for link in (mocap, truth) if link is not None]
        emulator = Emulator(
            world=world, firmware_config=firmware_config, key=key, faults=faults, seed=args.seed,
            device_link=device, gate=gate, mocap_link=mocap, truth_link=truth,
        )  # fmt: skip
        _print({
            "ready": True,
            "mode": "lockstep" if args.lockstep else "realtime",
            "listen": _bound_uri(device),
            "udp_port": getattr(device, "local_address", (None, None))[1],
            "device_id": args.device_id,
            "boot_id": emulator.firmware.boot_id,
            "vehicle": params.name,
            "wind": faults.wind,
        })  # fmt: skip
        parent_gone = InputEnd(sys.stdin.fileno()) if args.exit_with_parent else lambda: False
        stop = lambda: bool(stopping) or parent_gone()  # noqa: E731
        try:
            if args.lockstep:
                figures = run_lockstep(emulator, device, stop, sys.stdin, sys.stdout)
            else:
                figures = run_realtime(emulator, device, stop)
        except Exception as exc:
            # Whoever started us reads the summary: say why the device stopped, then fail.
            _print({"stopped": True, **emulator.summary(), "error": f"{type(exc).__name__}: {exc}"})
            raise
        _print({"stopped": True, **emulator.summary(), **figures})
    finally:
        for link in links:
            with contextlib.suppress(Exception):
                link.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0


def _bound_uri(link: Link) -> str:
    address = getattr(link, "local_address", None)
    if address is None:
        return link.uri
    scheme_rest = link.uri.split("://", 1)[1]
    query = scheme_rest.partition("?")[2]
    return f"udp://{address[0]}:{address[1]}" + (f"?{query}" if query else "")


def _print(record: dict[str, Any]) -> None:
    try:
        print(json.dumps(record), flush=True)
    except BrokenPipeError:
        # Nobody reads stdout any more (a parent that died): the record has no reader, and
        # stdout must not raise again when the interpreter flushes it at exit.
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - stdout for the rest of the process
