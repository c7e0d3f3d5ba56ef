"""`rgblimp station`: the real-time ground station for a vehicle and a mocap stream, with dashboard.

    rgblimp station --device udp://0.0.0.0:0?peer=192.168.4.1:47000 --mocap udp://0.0.0.0:47100 \\
        --key blimp.key [--controller mhe-mpc|pid|open-loop] [--truth URI] [--log flight.mcap] \\
        [--dashboard-port 8080] [--dashboard-host 127.0.0.1] [--no-dashboard] [--duration S] \\
        [--auto]

It runs station/runtime/loop.py (40 Hz control, 10 Hz heartbeat, readiness, safety supervisor,
flight log) and, unless --no-dashboard, the viser dashboard (ui/dashboard.py, served by a process
of its own: ui/dashboard_process.py) on 127.0.0.1:8080; the operator arms, releases, aborts and
changes the controller there. With --auto the station arms and releases by itself once READY,
flies once and stops when that flight has ended or been aborted: a scripted trial without a
browser (`rgblimp fly` flies the emulator the same way). It runs until Ctrl-C, SIGTERM or
--duration (with --auto, also the flight's end), then leaves the device safe (Abort in flight,
Disarm when armed), closes every link and flushes the log. It exits 130 after Ctrl-C, else 1 when
the control loop failed or the device never answered (why on stderr, and as "problem" in
--json), else 0.

Without --device (or with --estimate-only) it runs estimate-only (station/runtime/estimate_only.py):
no device link at all, the estimator on the mocap stream each tick, the dashboard and the log; on
a recorded flight (--mocap replay://FILE) it stops when the replay is over. This module is part
of the composition root: it wires the dashboard in.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

from comms import LinkError
from firmware_protocol.keys import KeyFileError, load_key
from station.commands.wind_map import MAP_HELP, load_option
from station.common.errors import UserError
from station.flight import catalogue
from station.flight.safety import SafetyLimits
from station.model import codegen
from station.model.codegen import CodegenError
from station.params.arena import load_arena
from station.params.vehicle import load_vehicle
from station.runtime.estimate_only import EstimateOnlyConfig, EstimateOnlyRuntime
from station.runtime.flight_log import FlightLogError
from station.runtime.loop import StationConfig, StationRuntime
from station.runtime.priority import current_policy, use_realtime_priority
from station.runtime.readiness import ReadinessRules


def add_live_arguments(p: argparse.ArgumentParser) -> None:
    """Options shared by `station` and the real-time `fly`."""
    p.add_argument("--vehicle", default="rgblimp-q", help="vehicle name or .toml (rgblimp-q)")
    p.add_argument(
        "--arena",
        default="paper",
        metavar="NAME|FILE",
        help="the arena: its limits, release and fans (paper; or a .toml like"
        " station/params/arenas/paper.toml)",
    )
    p.add_argument("--log", metavar="FILE", help="write every sample to this MCAP flight log")
    p.add_argument("--wind-map", default=None, metavar="FILE", help=MAP_HELP)
    p.add_argument(
        "--dashboard-port", type=int, default=8080, help="dashboard port (8080; 0 = any)"
    )
    p.add_argument(
        "--dashboard-host",
        default="127.0.0.1",
        help="address the dashboard binds (127.0.0.1; 0.0.0.0 exposes it to the network)",
    )
    p.add_argument("--no-dashboard", action="store_true", help="run without the dashboard")
    p.add_argument("--stats", action="store_true", help="add control-loop timing and CPU figures")
    p.add_argument(
        "--foxglove-port",
        type=int,
        default=None,
        metavar="N",
        help="also serve the live flight to Foxglove's WebSocket connection on this port (on"
        " --dashboard-host; 0 = any; the flight log's channels, live; pip install '.[foxglove]')",
    )
    p.add_argument(
        "--rt-priority",
        type=int,
        default=None,
        metavar="N",
        help="run the station's threads under SCHED_FIFO at priority N (Linux; needs root,"
        " CAP_SYS_NICE or `ulimit -r N`), so a browser on the same machine cannot starve the"
        " control loop (station/runtime/priority.py)",
    )


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "station",
        help="the real-time ground station for a vehicle and mocap, with the live dashboard",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--device", metavar="URI",
        help="device link URI: the device's udp://IP:PORT (sent to from any local port),"
        " udp://BIND:PORT?peer=IP:PORT or zenoh://...; without it the station runs"
        " estimate-only",
    )  # fmt: skip
    p.add_argument(
        "--mocap", required=True, metavar="URI",
        help="where mocap datagrams arrive (a link URI), natnet://SERVER_IP?rigid_body=ID for"
        " OptiTrack Motive, mocap://SYSTEM?host=H&body=NAME (Vicon, OptiTrack, Qualisys, VRPN,"
        " mock) or replay://FILE (a recorded flight; README: Flying with OptiTrack)",
    )  # fmt: skip
    p.add_argument("--key", metavar="FILE", help="the vehicle's protocol key file (with --device)")
    p.add_argument(
        "--estimate-only", action="store_true",
        help="no device link: the estimator on the mocap stream, the dashboard and the log,"
        " nothing commanded (the default without --device)",
    )  # fmt: skip
    p.add_argument("--truth", metavar="URI", help="ground truth from an emulator (optional)")
    p.add_argument("--controller", choices=catalogue.NAMES, default=catalogue.DEFAULT)
    p.add_argument("--duration", type=float, default=None, help="stop after S seconds")
    p.add_argument("--json", action="store_true", help="print one JSON summary on exit")
    p.add_argument(
        "--auto", action="store_true",
        help="arm and release once READY (no operator), fly once, stop when the flight is over",
    )  # fmt: skip
    add_live_arguments(p)
    p.set_defaults(run=run)


def start_live(
    config: StationConfig, args: argparse.Namespace, wind: str | None = None
) -> tuple[StationRuntime, Any]:
    """The runtime and (unless --no-dashboard) the dashboard, started; UserError on bad input."""
    if not 0 <= args.dashboard_port <= 65535:
        raise UserError(f"--dashboard-port {args.dashboard_port}: expected 0..65535")
    runtime = start_runtime(config, args)
    dashboard = None
    if not args.no_dashboard:
        try:
            dashboard = start_dashboard(runtime, args, wind)
        except BaseException:
            runtime.stop()
            raise
    return runtime, dashboard


def start_runtime(config: StationConfig, args: argparse.Namespace) -> StationRuntime:
    """The real-time station, started; its failures to start as UserErrors, worded."""
    params = load_vehicle(args.vehicle)
    if params.arm is None:
        raise UserError(
            f"--vehicle {args.vehicle}: the station flies vehicles with a moving-mass arm"
        )
    runtime = StationRuntime(config, params)
    announce_builds(args)
    try:
        runtime.start()
    except CodegenError as exc:
        raise UserError(
            f"--controller {config.controller}: {exc}; its solver is generated C"
            " (or choose --controller pid)"
        ) from None
    except LinkError as exc:
        raise UserError(f"link: {exc}") from None
    except FlightLogError as exc:
        # Refused at the start, where the operator asked for the log: nothing was armed, and a
        # scripted --auto trial fails at once instead of waiting on a station that cannot arm.
        runtime.stop()
        raise UserError(f"--log: {exc}; the station does not fly without it") from None
    except OSError as exc:
        runtime.stop()
        raise UserError(f"--log {config.log_path}: {exc}") from None
    if runtime.live is not None:  # on stderr: stdout may be one JSON document
        print(f"foxglove: {runtime.live.url} (Foxglove: Open connection, Foxglove WebSocket)",
              file=sys.stderr, flush=True)  # fmt: skip
    return runtime


def start_dashboard(
    station: Any, args: argparse.Namespace, wind: str | None = None, simulation: Any = None
) -> Any:
    """The dashboard on `station` (a runtime, or anything with its `submit` and `snapshot`), in
    a process of its own (ui/dashboard_process.py: the control loop shares no GIL with it)."""
    from ui.dashboard_process import DashboardProcess

    dashboard = DashboardProcess(
        station, host=args.dashboard_host, port=args.dashboard_port,
        controllers=catalogue.OPERATOR_CHOICES, wind=wind, arena=load_arena(args.arena),
        simulation=simulation,
    )  # fmt: skip
    dashboard.start()
    return dashboard


def announce_builds(args: argparse.Namespace) -> None:
    """Say on the human channel when generated solver C is about to be compiled: on a first
    run only (how long it takes: docs/experiments.md, Solver back ends); later runs load it
    from the cache and say nothing."""
    out = _human(args)
    said: list[str] = []

    def notice(name: str) -> None:
        if not said:
            said.append(name)
            print("compiling the solvers' generated C (first run only: about 15 s)", file=out,
                  flush=True)  # fmt: skip

    codegen.on_build = notice


def wait_live(done: Callable[[], bool], duration_s: float | None) -> str:
    """Block the main thread until `done()`, --duration, Ctrl-C or SIGTERM; says which."""
    stopping = threading.Event()
    previous = signal.signal(signal.SIGTERM, lambda *_: stopping.set())
    start = time.monotonic()
    try:
        while not stopping.is_set():
            if done():
                return "done"
            if duration_s is not None and time.monotonic() - start >= duration_s:
                return "duration"
            stopping.wait(0.05)
        return "signal"
    except KeyboardInterrupt:
        return "interrupted"
    finally:
        signal.signal(signal.SIGTERM, previous)


def exit_code(how: str, failed: bool) -> int:
    """The exit status once the device is safe and the summary printed, `how` from `wait_live`.

    Ctrl-C: 130, what a shell expects of an interrupted program (a script running it stops
    there). SIGTERM is how a supervisor (a service manager, a test harness) asks for the stop it
    then waits for, and the station stops cleanly: 0, which service managers count as a clean
    stop where 143 counts as a failure unless declared."""
    if how == "interrupted":
        return 130
    return 1 if failed else 0


def summary(runtime: StationRuntime, stats: bool) -> dict[str, Any]:
    """The station's end, for people and scripts; keys are only ever added ("problem": why the
    device was never heard, else None; "log_failure": why the flight log was cut, else None)."""
    snap = runtime.snapshot()
    out: dict[str, Any] = {
        "state": snap.state,
        "abort_reason": snap.abort_reason,
        "end_reason": snap.end_reason,
        "controller": snap.controller,
        "counters": snap.counters,
        "link": snap.link,
        "log": runtime.config.log_path,
        "log_failure": None if runtime.log is None else runtime.log.failure,
        "error": None if runtime.error is None else repr(runtime.error),
        "problem": None if runtime.session is None else runtime.session.silence(snap.t_s),
    }
    if stats:
        out["loop"] = {**runtime.tick_stats(), "scheduling": current_policy()}
    return out


def run(args: argparse.Namespace) -> int:
    if args.estimate_only or args.device is None:
        if args.wind_map is not None:
            raise UserError("--wind-map: an estimate-only station commands nothing to fly it")
        return run_estimate_only(args)
    if args.key is None:
        raise UserError("--key FILE: the vehicle's protocol key is needed with --device")
    try:
        key = load_key(args.key)
    except KeyFileError as exc:
        raise UserError(f"--key: {exc}") from None
    arena = load_arena(args.arena)
    config = StationConfig(
        device_uri=args.device, mocap_uri=args.mocap, key=key, truth_uri=args.truth,
        controller=args.controller, log_path=args.log, limits=SafetyLimits.of(arena),
        takeoff_s=arena.release.takeoff_s, takeoff_thrust_gf=arena.release.takeoff_thrust_gf,
        takeoff_mode=arena.release.takeoff_mode,
        auto_fly=args.auto, arena=arena, rt_priority=args.rt_priority,
        foxglove_port=args.foxglove_port, foxglove_host=args.dashboard_host,
        readiness=ReadinessRules.of(arena, load_vehicle(args.vehicle).battery),
        wind_map=load_option(args.wind_map, arena),
    )  # fmt: skip
    runtime, dashboard = start_live(config, args)
    try:
        if runtime.session is not None and runtime.session.notice:
            print(f"device link: {runtime.session.notice}", flush=True, file=_human(args))
        if dashboard is not None:
            print(f"dashboard: {dashboard.url}", flush=True, file=_human(args))
        if args.auto:
            print("waiting for READY, then arming and releasing", flush=True, file=_human(args))
        how = wait_live(
            lambda: not runtime.running or (args.auto and runtime.finished.is_set()), args.duration
        )
    finally:
        if dashboard is not None:
            dashboard.stop()
        runtime.stop()
    result = summary(runtime, args.stats)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"station stopped in state {result['state']} {result['abort_reason']}".rstrip())
        if args.stats:
            print(f"control loop: {result['loop']}")
    if result["problem"] is not None:
        print(f"rgblimp station: {result['problem']}", file=sys.stderr)
    say_log_failure("station", result)
    return exit_code(how, failed=runtime.error is not None or result["problem"] is not None)


def run_estimate_only(args: argparse.Namespace) -> int:
    """`rgblimp station` without a device: the estimator on the mocap stream, nothing sent."""
    if args.device is not None:
        raise UserError(
            f"--estimate-only with --device {args.device}: estimate-only opens no device link"
            " (drop --device, or --estimate-only to fly)"
        )
    if args.auto:
        raise UserError("--auto: nothing is flown estimate-only (no --device); drop --auto")
    if args.foxglove_port is not None:
        raise UserError(
            "--foxglove-port: estimate-only serves no Foxglove connection; give --log FILE and"
            " open the log in Foxglove"
        )
    if not 0 <= args.dashboard_port <= 65535:
        raise UserError(f"--dashboard-port {args.dashboard_port}: expected 0..65535")
    params = load_vehicle(args.vehicle)
    if args.rt_priority is not None:
        use_realtime_priority(args.rt_priority)
    config = EstimateOnlyConfig(
        mocap_uri=args.mocap,
        controller=args.controller,
        log_path=args.log,
        truth_uri=args.truth,
        arena=load_arena(args.arena),
    )
    runtime = EstimateOnlyRuntime(config, params)
    announce_builds(args)
    out = _human(args)
    print(f"estimate-only: no device link, nothing is commanded ({args.mocap})", file=out,
          flush=True)  # fmt: skip
    try:
        runtime.start()
    except CodegenError as exc:
        raise UserError(f"--controller {config.controller}: {exc}") from None
    except LinkError as exc:
        raise UserError(f"link: {exc}") from None
    except FlightLogError as exc:
        runtime.stop()
        raise UserError(f"--log: {exc}") from None
    dashboard = None
    try:
        if not args.no_dashboard:
            from ui.dashboard_process import DashboardProcess

            dashboard = DashboardProcess(
                runtime, host=args.dashboard_host, port=args.dashboard_port,
                controllers=(), arena=load_arena(args.arena),
            )  # fmt: skip
            dashboard.start()
            print(f"dashboard: {dashboard.url}", flush=True, file=out)
        how = wait_live(lambda: not runtime.running or runtime.finished.is_set(), args.duration)
    finally:
        if dashboard is not None:
            dashboard.stop()
        runtime.stop()
    result = estimate_only_summary(runtime, args.stats)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        wind = result["estimate"]["wind_ned_mps"]
        print(
            f"estimate-only: {result['counters']['mocap frames']} mocap frames,"
            f" {result['estimates']} estimates, wind estimate {wind} m/s NED; nothing commanded"
        )
    say_log_failure("station", result)
    return exit_code(how, failed=runtime.error is not None)


def estimate_only_summary(runtime: EstimateOnlyRuntime, stats: bool) -> dict[str, Any]:
    """The estimate-only station's end: the keys of `summary` where they mean something, and
    "mode", "estimator", "estimates" and the last "estimate"."""
    snap = runtime.snapshot()
    est = runtime.last_estimate
    out: dict[str, Any] = {
        "mode": "estimate-only",
        "state": snap.state,
        "controller": snap.controller,
        "estimator": runtime.estimator_name,
        "estimates": runtime.estimates,
        "estimate": {
            "x": None if est is None else [float(v) for v in est.x],
            "wind_ned_mps": None if est is None else [round(float(v), 4) for v in est.wind_ned_mps],
        },
        "pose_ned": snap.pose_ned,
        "counters": snap.counters,
        "readiness_reasons": list(snap.readiness_reasons),
        "log": runtime.config.log_path,
        "log_failure": None if runtime.log is None else runtime.log.failure,
        "error": None if runtime.error is None else repr(runtime.error),
        "problem": None,
    }
    if stats:
        out["loop"] = runtime.tick_stats()
    return out


def say_log_failure(command: str, result: dict[str, Any]) -> None:
    """On stderr, when the flight log was cut: the operator must not take it for complete."""
    if result.get("log_failure"):
        lost = result["counters"].get("log write failures", 0)
        print(
            f"rgblimp {command}: the flight log {result['log']} was cut: {result['log_failure']}"
            f" ({lost} writes lost)",
            file=sys.stderr,
        )


def _human(args: argparse.Namespace):
    """Where human-readable progress goes: stderr when stdout carries one JSON document."""
    return sys.stderr if getattr(args, "json", False) else sys.stdout
