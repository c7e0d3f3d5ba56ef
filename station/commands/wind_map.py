"""`rgblimp wind-map fit|show|clear`: the arena's wind map (station/estimation/wind_map.py) from
the command line.

- `fit LOG... --out FILE [--update]`: the MHE's estimates of flight logs (MCAP, `rgblimp fly
  --log` / `station --log`) into a map written to FILE (`--update`: added to the map already
  there); the map's error along the logs' paths against the true wind they recorded (simulated
  flights) and, with `--wind`, against that scenario's steady wind.
- `show FILE`: its arena, grid, flights, samples, where it knows the wind (confidence ≥
  `--min-confidence`), the mean and maximum speed there, the wind it knows at the releaser and
  the release heading for it (the arena file's `release.heading_deg`: turn the releaser into a
  side wind), with `--wind` its error against that scenario over those cells, and with
  `--benchmark` the cost of one query of 40 points.
- `clear FILE`: the same grid and arena, knowing nothing.

JSON (`--json`), one document: fit {"out", "logs": [{"log", "samples", "source"}], "map": {the
summary below}, "error_recorded" and "error_steady" ({"rms_mps", "mean_mps", "max_mps", "points",
"against"} or None)}; show {"file", "map": {"arena", "flights", "sources", "samples", "cell_m",
"sigma_m", "shape", "extent_ned_m", "min_confidence", "known_cells", "known_extent_ned_m",
"mean_wind_mps", "max_wind_mps"}, "release" ({"position_ned_m", "wind_ned_mps", "confidence",
"heading_deg" (None where the map does not know the releaser's wind)} or None when the map's arena
is not a shipped one and no `--arena` is given), "wind", "error" ({"rms_mps", "max_mps", "cells"}
or None),
"benchmark" ({"points", "calls", "p50_us", "p99_us"} or None)}; clear {"file", "arena",
"flights_cleared"}.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from station.commands.winds import check_wind
from station.common.errors import UserError
from station.common.jsonable import jsonable
from station.common.settings import SettingsError
from station.estimation.wind_map import WindMap, load_wind_map
from station.experiments import wind_maps as wm
from station.params.arena import Arena, load_arena

MAP_HELP = "the arena's wind map (rgblimp wind-map fit) for mhe-mpc-map and the dashboard"


def load_option(path: str | None, arena: Arena, option: str = "--wind-map") -> WindMap | None:
    """The map of a `--wind-map FILE` option (None without one); UserError if it cannot be read
    or was learned in another arena than the one flown."""
    if path is None:
        return None
    try:
        wind_map = load_wind_map(path)
    except UserError as exc:
        raise UserError(f"{option}: {exc}") from None
    if wind_map.arena != arena.name:
        raise UserError(
            f"{option} {path}: learned in arena {wind_map.arena!r}, this flight is in "
            f"{arena.name!r}"
        )
    return wind_map


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("wind-map", help="fit, show or clear the arena's wind map")
    verbs = p.add_subparsers(dest="verb", metavar="VERB", required=True)
    fit = verbs.add_parser("fit", help="the map of flight logs' wind estimates")
    fit.add_argument("logs", nargs="+", metavar="LOG", help="MCAP flight logs")
    fit.add_argument("--out", required=True, metavar="FILE", help="the map file to write (.npz)")
    fit.add_argument("--update", action="store_true", help="add to the map already in --out")
    fit.add_argument("--arena", default="paper", help="the arena flown (default paper)")
    fit.add_argument("--wind", default=None, help="the wind flown: measure the map against it")
    fit.add_argument("--json", action="store_true", help="print one JSON document")
    fit.set_defaults(run=run_fit)
    show = verbs.add_parser("show", help="what a map knows")
    show.add_argument("file", metavar="FILE")
    show.add_argument("--wind", default=None, help="a wind scenario to measure the map against")
    show.add_argument(
        "--min-confidence", type=float, default=0.5, help="a cell known from this (0.5)"
    )
    show.add_argument(
        "--arena", default=None, help="the map's arena, a name or file (default: the one it names)"
    )
    show.add_argument("--benchmark", action="store_true", help="time a query of 40 points")
    show.add_argument("--json", action="store_true", help="print one JSON document")
    show.set_defaults(run=run_show)
    clear = verbs.add_parser("clear", help="forget what a map learned")
    clear.add_argument("file", metavar="FILE")
    clear.add_argument("--json", action="store_true", help="print one JSON document")
    clear.set_defaults(run=run_clear)


def _print_json(doc: dict[str, Any]) -> None:
    json.dump(jsonable(doc), sys.stdout, allow_nan=False)
    sys.stdout.write("\n")


def _err(e: dict[str, Any] | None) -> str:
    if e is None:
        return "—"
    return f"RMS {e['rms_mps']:.3f} m/s, max {e['max_mps']:.3f} m/s"


def run_fit(args: argparse.Namespace) -> int:
    arena = load_arena(args.arena)
    wind = None if args.wind is None else check_wind("--wind", args.wind)
    out = Path(args.out)
    base = load_wind_map(out) if args.update and out.exists() else None
    wind_map, logs, flights = wm.fit_logs(args.logs, arena, base)
    truth = None if wind is None else wm.scenario_truth(wind, arena)
    report: dict[str, Any] = {
        "out": str(out),
        "logs": logs,
        "map": wm.map_summary(wind_map),
        "error_recorded": wm.pooled_error(wind_map, flights),
        "error_steady": None if truth is None else wm.pooled_error(wind_map, flights, truth),
    }
    wind_map.save(out)
    if args.json:
        _print_json(report)
        return 0
    for row in logs:
        print(f"{row['log']}: {row['samples']} estimates")
    _print_summary(report["map"])
    print(f"error along the flights, against their recorded wind: {_err(report['error_recorded'])}")
    if truth is not None:
        print(f"error along the flights, against {args.wind}: {_err(report['error_steady'])}")
    print(f"written: {out}")
    return 0


def _print_summary(s: dict[str, Any]) -> None:
    low, high = s["extent_ned_m"]
    cells = "×".join(str(n) for n in s["shape"])
    size = "×".join(f"{c:g}" for c in s["cell_m"])
    print(
        f"arena {s['arena']}: {s['flights']} flights, {s['samples']:.0f} samples; grid "
        f"{cells} cells of {size} m from "
        f"{np.round(low, 2).tolist()} to {np.round(high, 2).tolist()} m (NED)"
    )
    if s["known_cells"] == 0:
        print(f"known (confidence ≥ {s['min_confidence']:g}): nowhere")
        return
    k_low, k_high = s["known_extent_ned_m"]
    print(
        f"known (confidence ≥ {s['min_confidence']:g}): {s['known_cells']} cells from "
        f"{np.round(k_low, 2).tolist()} to {np.round(k_high, 2).tolist()} m; wind there mean "
        f"{s['mean_wind_mps']:.2f} m/s, max {s['max_wind_mps']:.2f} m/s"
    )


def _show_arena(option: str | None, named: str, needed: bool) -> Arena | None:
    """`show`'s arena: `--arena`, else the one the map names if it is a shipped one (None if
    not, unless `needed`: then the words why)."""
    try:
        return load_arena(option or named)
    except SettingsError:
        if option is not None or needed:
            raise
        return None


def _print_release(release: dict[str, Any] | None, arena: str) -> None:
    if release is None:
        print(f"at the releaser: give --arena FILE (arena {arena!r} is not a shipped one)")
        return
    north, east, _ = release["wind_ned_mps"]
    towards = math.degrees(math.atan2(east, north)) % 360
    wind = (
        f"wind {math.hypot(north, east):.2f} m/s towards {towards:.0f}°"
        f" (confidence {release['confidence']:.2f})"
    )
    heading = release["heading_deg"]
    if heading is None:
        print(f"at the releaser: {wind}, not known; fly it first")
        return
    print(f"at the releaser: {wind}; release heading {heading:+.0f}° (release.heading_deg)")


def benchmark(wind_map: WindMap, points: int = 40, calls: int = 2000) -> dict[str, Any]:
    """The cost of `wind_at` for `points` positions along the arena's centreline (µs)."""
    x = np.linspace(0.0, 6.0, points)
    p = np.stack([x, np.zeros(points), np.full(points, -1.5)], axis=1)
    wind_map.wind_at(p)  # the smoothed grid is built on the first query
    times = []
    for _ in range(calls):
        start = time.perf_counter()
        wind_map.wind_at(p)
        times.append(time.perf_counter() - start)
    us = np.array(times) * 1e6
    return {
        "points": points,
        "calls": calls,
        "p50_us": float(np.percentile(us, 50)),
        "p99_us": float(np.percentile(us, 99)),
    }


def run_show(args: argparse.Namespace) -> int:
    if not 0.0 < args.min_confidence <= 1.0:
        raise UserError(f"--min-confidence must be in (0, 1], got {args.min_confidence}")
    wind = None if args.wind is None else check_wind("--wind", args.wind)
    wind_map = load_wind_map(args.file)
    summary = wm.map_summary(wind_map, args.min_confidence)
    arena = _show_arena(args.arena, wind_map.arena, needed=wind is not None)
    release = None if arena is None else wm.release_suggestion(wind_map, arena, args.min_confidence)
    error = None
    if wind is not None and arena is not None:
        truth = wm.scenario_truth(wind, arena)
        error = wm.known_cells_error(wind_map, truth, args.min_confidence)
    report = {
        "file": str(args.file),
        "map": summary,
        "release": release,
        "wind": args.wind,
        "error": error,
        "benchmark": benchmark(wind_map) if args.benchmark else None,
    }
    if args.json:
        _print_json(report)
        return 0
    print(f"{args.file}:")
    _print_summary(summary)
    _print_release(release, wind_map.arena)
    if wind is not None:
        cells = "no cells" if error is None else f"{error['cells']} cells"
        print(f"against {args.wind} (steady) over the known {cells}: {_err(error)}")
    b = report["benchmark"]
    if b is not None:
        print(
            f"query of {b['points']} points: p50 {b['p50_us']:.1f} µs, p99 {b['p99_us']:.1f} µs "
            f"({b['calls']} calls)"
        )
    return 0


def run_clear(args: argparse.Namespace) -> int:
    wind_map = load_wind_map(args.file)
    flights = wind_map.flights
    wind_map.cleared().save(args.file)
    if args.json:
        _print_json({"file": str(args.file), "arena": wind_map.arena, "flights_cleared": flights})
    else:
        print(f"{args.file}: cleared ({flights} flights forgotten), arena {wind_map.arena}")
    return 0
