"""`rgblimp fly`: fly the emulated blimp through the paper's experiment and say where it went.

By default the flight is REAL-TIME, the product's main job end to end: a fresh key (in memory,
handed to the emulator on its stdin), the device emulator (`rgblimp device-emulator --realtime`, a
child process on free loopback ports, with its mocap and ground-truth streams, that ends when this
process does, even killed), the real-time station (station/runtime/loop.py) against it over UDP
and the live dashboard (ui/dashboard.py; its URL is printed). Once the vehicle is READY the
station arms and releases it, flies until |y| ≥ 2 m (a safety abort), x ≥ 6 m, the floor or
`--duration`, prints the track (of the last released flight only), keeps the dashboard up for
`--linger` seconds and shuts everything down (child ended, links closed, log flushed); Ctrl-C
does the same, the report included, and exits 130.

`--manual`: the operator flies from the dashboard (Arm, Release, Abort; "Fly again" in a wind
chosen there restarts the emulated vehicle: station/simulation/manual.py says why). The session
ends on Ctrl-C, SIGTERM, the emulator's end, or `--wait` seconds without a release (never during
a flight); it says why on stderr, prints every released flight separately, and exits 1 when
nothing was flown.

`--lockstep` flies the same flight core (station/flight/core.py: estimator, controller, safety
supervisor, end and abort rules) against the plant in simulated time (station/simulation/
lockstep.py), far faster than real time, with the same defaults, the same printed track and the
same JSON: `station.counters` carries the same names (station/flight/counters.py) in both.
`takeoff_mode` in the JSON says which take-off was flown (the arena file's
`release.takeoff_mode`: "hold", the paper's, or "controlled"), `release_heading_deg` the
releaser's heading it started from (`release.heading_deg`: 0, the paper's, along +x).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import replace

import numpy as np

from firmware_protocol.state import DOWN, EAST, NORTH, V_BODY, YAW
from sim_device.faults import FaultConfig
from sim_device.wind import SCENARIOS
from station.commands.station import (
    add_live_arguments,
    announce_builds,
    exit_code,
    say_log_failure,
    start_dashboard,
    start_live,
    start_runtime,
    summary,
    wait_live,
)
from station.commands.wind_map import load_option
from station.commands.winds import FILE_HELP, check_wind, drawn_fans
from station.commands.winds import HELP as WIND_HELP
from station.common.errors import UserError
from station.common.settings import SettingsError, load_toml
from station.flight import catalogue
from station.flight.metrics import FlightMetrics, flight_metrics
from station.flight.safety import SafetyLimits
from station.params.arena import load_arena
from station.params.vehicle import VehicleParams, load_vehicle
from station.runtime.flight_log import FlightLogError
from station.runtime.loop import StationConfig
from station.runtime.readiness import ReadinessRules
from station.simulation.emulated_vehicle import EmulatedVehicle
from station.simulation.lockstep import FlightResult, FlightSettings, run_flight
from station.simulation.manual import ManualSession
from ui.controls import Simulation


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "fly",
        help="fly the emulated blimp in real time with the live dashboard; print where it went",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--lockstep", action="store_true", help="simulated time instead (no emulator, no dashboard)"
    )
    p.add_argument(
        "--controller",
        choices=catalogue.NAMES,
        default=None,
        help="mhe-mpc (the default, in real time and lockstep; the PID when no C compiler is"
        " installed), pid, open-loop, or a back end by name (mhe-mpc-dompc, ...)",
    )
    p.add_argument(
        "--wind", default=None, help=WIND_HELP + " (default: the --faults file's, else calm)"
    )
    p.add_argument("--wind-file", default=None, metavar="F", help=FILE_HELP + " (for --wind)")
    p.add_argument(
        "--transport",
        choices=("udp", "zenoh"),
        default="udp",
        help="the station's link to the emulated device: udp (default) or a Zenoh session on a "
        "free loopback port (real time only)",
    )
    p.add_argument(
        "--faults", metavar="FILE",
        help="the emulator's fault injection (TOML, sim_device/faults.py: link loss, latency,"
        " mocap dropouts, reboots, wind; --wind overrides its wind; real time only)",
    )  # fmt: skip
    p.add_argument("--duration", type=float, default=12.0, help="time limit, s (12)")
    p.add_argument("--seed", type=int, default=0, help="seeds turbulence and mocap noise")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.add_argument(
        "--manual", action="store_true", help="wait for the operator's Arm and Release buttons"
    )
    p.add_argument(
        "--wait",
        type=float,
        default=300.0,
        metavar="S",
        help="with --manual: how long to wait for the operator's next release (after the start,"
        " after each flight and each Fly again) before stopping, saying so (300)",
    )
    p.add_argument(
        "--linger",
        type=float,
        default=5.0,
        metavar="S",
        help="keep the dashboard up S seconds after the flight (5; 0 to exit at once)",
    )
    add_live_arguments(p)
    p.set_defaults(run=run)


def _track(t_s: np.ndarray, x: np.ndarray, every_s: float = 1.0) -> list[dict[str, float]]:
    rows, next_t = [], 0.0
    last = len(t_s) - 1
    for k, t in enumerate(t_s):
        if t + 1e-9 >= next_t or k == last:
            rows.append(
                {
                    "t_s": round(float(t), 3),
                    "x_m": float(x[k][NORTH]),
                    "y_m": float(x[k][EAST]),
                    "altitude_m": float(-x[k][DOWN]),
                    "heading_deg": math.degrees(float(x[k][YAW])),
                    "speed_mps": float(np.linalg.norm(x[k][V_BODY])),
                }
            )
            next_t += every_s
    return rows


def run(args: argparse.Namespace) -> int:
    if not args.duration > 0:
        raise UserError(f"--duration must be positive, got {args.duration}")
    if args.linger < 0:
        raise UserError(f"--linger must be ≥ 0, got {args.linger}")
    if not args.wait > 0:
        raise UserError(f"--wait must be positive, got {args.wait}")
    params = load_vehicle(args.vehicle)
    if params.arm is None:
        raise UserError(f"vehicle {params.name!r} has no continuum arm; fly needs one (rgblimp-q)")
    if args.lockstep:
        for option, given in (
            ("--manual", args.manual),
            ("--transport", args.transport != "udp"),
            ("--faults", args.faults is not None),
            ("--rt-priority", args.rt_priority is not None),
            ("--foxglove-port", args.foxglove_port is not None),
        ):
            if given:
                raise UserError(f"{option} needs the real-time flight (without --lockstep)")
    if args.wind_file is not None:
        if args.wind is not None:
            raise UserError("give --wind or --wind-file, not both")
        args.wind = check_wind("--wind-file", args.wind_file)
    if args.wind is None:
        args.wind = _faults(args.faults).wind if args.faults else "calm"
    args.wind = check_wind(
        "--wind", args.wind
    )  # before a child process starts or a solver is built
    if args.controller is None:
        args.controller, why = catalogue.default_name()
        if why:
            print(f"note: {why}", file=sys.stderr)
    announce_builds(args)
    if args.lockstep:  # Ctrl-C there raises KeyboardInterrupt: 130 from station.cli
        report, how = _fly_lockstep(args, params), "done"
    elif args.manual:
        report, how = _fly_manual(args)
    else:
        report, how = _fly_realtime(args)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        _print_report(report, load_arena(args.arena).release.altitude_m)
    say_log_failure("fly", report["station"])
    if args.manual and how != "interrupted":
        print(f"rgblimp fly --manual: {report['manual_end']}", file=sys.stderr)
        return 0 if report["flights"] else 1
    return exit_code(how, failed=False)


def _faults(path: str) -> FaultConfig:
    """The --faults file, checked before the emulator starts (it reads the same file)."""
    try:
        return load_toml(FaultConfig, path)
    except SettingsError as exc:  # names the file
        raise UserError(f"--faults: {exc}") from None
    except (ValueError, TypeError) as exc:
        raise UserError(f"--faults {path}: {exc}") from None


def _fly_lockstep(args: argparse.Namespace, params: VehicleParams) -> dict:
    try:
        settings = FlightSettings.in_arena(
            load_arena(args.arena), wind=args.wind, time_limit_s=args.duration, seed=args.seed
        )
        wind_map = load_option(args.wind_map, load_arena(args.arena))
        estimator, controller = catalogue.make_pair(args.controller, params, wind_map=wind_map)
        estimator.setup()
        controller.setup()
        result = run_flight(params, estimator, controller, settings, log_path=args.log)
    except ValueError as exc:  # a bad wind scenario or setting, worded by its module
        raise UserError(str(exc)) from None
    except FlightLogError as exc:
        raise UserError(f"--log: {exc}; the flight is not flown without it") from None
    return {
        "vehicle": params.name,
        "controller": args.controller,
        "wind": args.wind,
        "takeoff_mode": settings.takeoff_mode,
        "release_heading_deg": settings.arena.release.heading_deg,
        "mode": "lockstep",
        "exit_reason": result.exit_reason,
        "track": _track(result.t_s, result.x_true),
        "metrics": result.metrics.as_dict(),
        "station": _lockstep_summary(args, result),
    }


def _lockstep_summary(args: argparse.Namespace, result: FlightResult) -> dict:
    """The same keys as the real-time station's summary (station/commands/station.py)."""
    aborted = bool(result.aborted) or result.exit_reason == "plant-diverged"
    out = {
        "state": "ABORTED" if aborted else "ENDED",
        "abort_reason": result.aborted,
        "end_reason": "" if aborted else result.exit_reason,
        "controller": args.controller,
        "counters": result.counters,
        "link": {},
        "log": args.log,
        "log_failure": result.log_failure,
        "error": None,
        "problem": None,
    }
    if args.stats:
        out["loop"] = {"ticks": result.counters["ticks"], "simulated_s": float(result.t_s[-1])}
    return out


def _vehicle(args: argparse.Namespace, wind: str) -> EmulatedVehicle:
    return EmulatedVehicle(
        wind=wind, seed=args.seed, vehicle=args.vehicle, transport=args.transport,
        arena=args.arena, extra_args=("--faults", args.faults) if args.faults else (),
        rt_priority=args.rt_priority,
    )  # fmt: skip


def _config(args: argparse.Namespace, vehicle: EmulatedVehicle) -> StationConfig:
    arena = load_arena(args.arena)
    return StationConfig(
        device_uri=vehicle.device_uri, mocap_uri=vehicle.mocap_uri, key=vehicle.key,
        truth_uri=vehicle.truth_uri, controller=args.controller, log_path=args.log,
        max_flight_s=args.duration, auto_fly=not args.manual, limits=SafetyLimits.of(arena),
        takeoff_s=arena.release.takeoff_s, takeoff_thrust_gf=arena.release.takeoff_thrust_gf,
        takeoff_mode=arena.release.takeoff_mode,
        readiness=ReadinessRules.of(arena, load_vehicle(args.vehicle).battery), arena=arena,
        rt_priority=args.rt_priority, foxglove_port=args.foxglove_port,
        foxglove_host=args.dashboard_host, fans=drawn_fans(vehicle.wind, arena),
        wind_map=load_option(args.wind_map, arena),
    )  # fmt: skip


def _fly_realtime(args: argparse.Namespace) -> tuple[dict, str]:
    """The report, and how the run ended (`wait_live`'s word, the linger's if it lingered)."""
    human = sys.stderr if args.json else sys.stdout
    with _vehicle(args, args.wind) as vehicle:
        runtime, dashboard = start_live(_config(args, vehicle), args, wind=args.wind)
        try:
            if dashboard is not None:
                print(f"dashboard: {dashboard.url}", file=human, flush=True)
            _say(human, args, "waiting for READY, then arming and releasing")
            # Real time is bounded: readiness and arming take a second or two, then the flight.
            how = ended = wait_live(lambda: runtime.finished.is_set() or not vehicle.running,
                                    args.duration + 60.0)  # fmt: skip
            if dashboard is not None and args.linger > 0 and how == "done":
                _say(human, args, f"flight over; dashboard up for {args.linger:g} s more")
                ended = wait_live(lambda: False, args.linger)
        finally:
            if dashboard is not None:
                dashboard.stop()
            runtime.stop()
            emulator = vehicle.stop()
    return _realtime_report(args, runtime, emulator, how), ended


def _fly_manual(args: argparse.Namespace) -> tuple[dict, str]:
    """The operator flies from the dashboard: Arm, Release, Abort, and Fly again in a wind of
    their choice (station/simulation/manual.py), until Ctrl-C, SIGTERM, the emulator's end or
    `--wait` s without a release; the report has every flight, and why the session ended."""
    human = sys.stderr if args.json else sys.stdout
    session = ManualSession(
        lambda wind: _vehicle(args, wind),
        lambda vehicle: start_runtime(_config(args, vehicle), args),
        args.wind,
    )
    dashboard = None
    try:
        if not args.no_dashboard:
            winds = tuple(dict.fromkeys((args.wind, *SCENARIOS)))
            simulation = Simulation(winds, args.wind, session.request)
            dashboard = start_dashboard(session, args, args.wind, simulation)
            print(f"dashboard: {dashboard.url}", file=human, flush=True)
        _say(human, args, "--manual: waiting for the operator's Arm and Release")
        how, end = _operate(session, args, human)
    finally:
        if dashboard is not None:
            dashboard.stop()
        emulator = session.stop()
    runtime = session.runtime
    report = _realtime_report(args, runtime, emulator, how)
    flights = [_flight_report(args, f.samples, f.control_period_s) | {"wind": f.wind,
               "exit_reason": f.end or "stopped"} for f in session.flights()]  # fmt: skip
    report["flights"] = flights
    report["manual_end"] = end
    report["wind"] = session.wind
    if flights:  # the last flight's, as the automatic flight reports its one
        report["track"], report["metrics"] = flights[-1]["track"], flights[-1]["metrics"]
        report["exit_reason"] = flights[-1]["exit_reason"]
    else:
        report["exit_reason"] = "not flown"
    return report, how


def _operate(session: ManualSession, args: argparse.Namespace, human) -> tuple[str, str]:
    """Serve the operator until the session ends: `wait_live`'s word and why, in words."""
    while True:
        released = len(session.runtime.flights)

        def stop_waiting(released: int = released) -> bool:
            rt = session.runtime
            flying = rt.snapshot().state in ("ARMED", "FLYING")
            return session.asked() or not session.vehicle.running or (
                len(rt.flights) > released and not flying
            )  # fmt: skip

        how = wait_live(stop_waiting, args.wait)
        if how in ("signal", "interrupted"):
            return how, "stopped by " + ("SIGTERM" if how == "signal" else "Ctrl-C")
        if how == "duration":
            if session.runtime.snapshot().state in ("ARMED", "FLYING"):
                continue  # never stop a flight in progress for the wait
            flown = len(session.flights())
            return how, (
                f"stopped after {args.wait:g} s (--wait) without a release;"
                f" {flown} flight{'s' if flown != 1 else ''} flown"
            )
        if not session.vehicle.running:
            return "done", "the emulated vehicle exited"
        wind = session.relaunch_if_asked()
        if wind is not None:
            print(f"fly again: the emulated vehicle restarted in wind {wind}", file=human,
                  flush=True)  # fmt: skip


def _say(human, args: argparse.Namespace, text: str) -> None:
    if not args.json:
        print(text, file=human, flush=True)


def _realtime_report(args: argparse.Namespace, runtime, emulator: dict, how: str) -> dict:
    snap = runtime.snapshot()
    samples = runtime.track
    exit_reason = (
        runtime.exit_reason
        or (snap.abort_reason and "aborted")
        or {"signal": "interrupted", "interrupted": "interrupted", "duration": "timed out"}.get(how)
        or ("" if runtime.finished.is_set() else "emulator exited")
        or "not flown"
    )
    report = {
        "vehicle": runtime.params.name,
        "controller": args.controller,
        "wind": args.wind,
        "takeoff_mode": runtime.core.rules.takeoff_mode,
        "release_heading_deg": runtime.config.arena.release.heading_deg,
        "mode": "realtime",
        "exit_reason": exit_reason,
        "track": [],
        "metrics": {},
        "station": summary(runtime, args.stats),
        "emulator": {
            k: emulator.get(k)
            for k in ("setpoints_accepted", "mocap_sent", "state")
            + tuple(k for k in ("error", "exit_code") if k in emulator)
        },
    }
    if samples:
        flight = _flight_report(args, samples, runtime.config.control_period_s)
        report["track"], report["metrics"] = flight["track"], flight["metrics"]
    return report


def _flight_report(args: argparse.Namespace, samples: list, control_period_s: float) -> dict:
    """One released flight's track and metrics (empty when it has no sample)."""
    if not samples:
        return {"track": [], "metrics": {}}
    t = np.array([s.t_s for s in samples])
    x = np.array([s.x for s in samples])
    u = np.array([s.u for s in samples])
    controlled = np.array([s.controlled for s in samples], dtype=bool)
    metrics = flight_metrics(
        x, u, controlled, load_arena(args.arena).release.altitude_m, control_period_s
    )
    metrics = replace(metrics, duration_s=float(t[-1]))
    return {"track": _track(t, x), "metrics": metrics.as_dict()}


def _print_report(report: dict, altitude_m: float) -> None:
    mode = " (real time)" if report.get("mode") == "realtime" else ""
    flights = report.get("flights")
    if flights and len(flights) > 1:  # --manual flew more than once: each flight on its own
        for k, flight in enumerate(flights, 1):
            print(
                f"flight {k} of {len(flights)}: {report['vehicle']}, {report['controller']},"
                f" wind {flight['wind']}{mode}: released at x = 0, {altitude_m:g} m up"
            )
            _print_track(flight["track"], flight["metrics"], flight["exit_reason"])
    else:
        print(
            f"{report['vehicle']}, {report['controller']}, wind {report['wind']}{mode}:"
            f" released at x = 0, {altitude_m:g} m up"
        )
        if not report["track"]:
            station = report.get("station", {})
            print(f"not flown: state {station.get('state')} {station.get('abort_reason', '')}")
            return
        _print_track(report["track"], report["metrics"], report["exit_reason"])
    if "station" in report and report["station"].get("loop"):
        print(f"control loop: {report['station']['loop']}")


def _print_track(track: list[dict], metrics: dict, exit_reason: str) -> None:
    if not track:
        print(f"no sample recorded ({exit_reason})")
        return
    print(f"{'t s':>6} {'x m':>7} {'y m':>7} {'alt m':>7} {'head deg':>9} {'V m/s':>6}")
    for r in track:
        print(
            f"{r['t_s']:6.1f} {r['x_m']:7.2f} {r['y_m']:7.2f} {r['altitude_m']:7.2f}"
            f" {r['heading_deg']:9.1f} {r['speed_mps']:6.2f}"
        )
    m = FlightMetrics(**metrics)
    end = track[-1]
    print(
        f"ended after {m.duration_s:.1f} s ({exit_reason}) at x = {end['x_m']:.2f} m,"
        f" y = {end['y_m']:+.2f} m, altitude {end['altitude_m']:.2f} m;"
        f" RMSE y {m.rmse_y_m:.2f} m, RMSE heading {m.rmse_psi_deg:.1f} deg"
    )
