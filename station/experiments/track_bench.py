"""Track holding and the wind map, measured: the campaign's trials with the figures the paper's
table lacks (final altitude, worst heading) and the map pair flown with the true wind as its map.

Each trial is a campaign trial (station/experiments/campaign.py: the same seeds, release jitter
and lockstep flight), so the rows compare with `rgblimp campaign`'s. `mhe-mpc-map` flies with
`OracleWindMap` of the trial's wind (the ceiling a learned map can reach); every other pair as
the catalogue builds it.

    python -m station.experiments.track_bench [--controllers A,B] [--winds W1,W2]
        [--wind-file F ...] [--trials 5] [--seed 0] [--takeoff hold|controlled]
        [--release-heading DEG|into-wind] [--around SPEED[,STEP]] [--jobs 2] [--json]

`--takeoff` flies the paper's arena with that `release.takeoff_mode` (station/params/arena.py;
"hold", the paper's 1 s take-off, by default). `--release-heading` turns its releaser
(`release.heading_deg`; 0, the paper's, by default); "into-wind": for each wind the heading
`release_heading_deg` suggests for its mean wind at the releaser (what `rgblimp wind-map show`
prints for a map). `--around 0.7,5` adds a steady 0.7 m/s wind towards every 5° (0°: +x, a
tailwind; 90°: +y), as wind files named like examples/winds/ (`uniform-0.7-to-090`: a name
seeds its trials, so the shipped files' directions fly the same trials).

(docs/experiments.md, Track holding).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from station.experiments.campaign import TrialSpec, fly_spec, plan
from station.experiments.oracle_map import OracleWindMap
from station.experiments.wind_maps import release_suggestion
from station.flight import catalogue
from station.params.arena import TAKEOFF_MODES, Arena, TakeoffMode, paper_arena
from station.simulation.winds import scenario_label


def fly(spec: TrialSpec) -> dict[str, Any]:
    """One trial's figures; a map-predicting controller flies with the oracle map of its wind."""
    uses_map = catalogue.canonical(spec.controller) in catalogue.MAP_PAIRS
    result = fly_spec(spec, OracleWindMap.of(spec.wind) if uses_map else None)
    m = result.metrics
    lateral = spec.arena.limits.lateral_limit_m
    return {
        "final_y_m": m.final_y_m,
        "rmse_y_m": m.rmse_y_m,
        "final_altitude_m": float(-result.x_true[-1, 2]),
        "max_abs_psi_deg": m.max_abs_psi_deg,
        "exit_reason": result.exit_reason,
        "in_corridor": bool(np.all(np.abs(result.x_true[:, 1]) < lateral)),
        "reached_end": result.exit_reason == "arena-end",
    }


def rows(specs: list[TrialSpec], results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (controller, wind): per-trial lists and their means."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    headings: dict[tuple[str, str], float] = {}
    for spec, r in zip(specs, results, strict=True):
        groups.setdefault((spec.controller, spec.wind), []).append(r)
        headings[(spec.controller, spec.wind)] = spec.arena.release.heading_deg
    out = []
    for (controller, wind), rs in groups.items():
        final = [abs(r["final_y_m"]) for r in rs]
        out.append(
            {
                "controller": controller,
                "wind": scenario_label(wind),
                "final_y_m": [r["final_y_m"] for r in rs],
                "final_abs_y_mean_m": float(np.mean(final)),
                "final_abs_y_max_m": float(np.max(final)),
                "rmse_y_m": float(np.mean([r["rmse_y_m"] for r in rs])),
                "final_altitude_mean_m": float(np.mean([r["final_altitude_m"] for r in rs])),
                "max_abs_psi_deg": float(max(r["max_abs_psi_deg"] for r in rs)),
                "reached_end_in_corridor": sum(r["reached_end"] and r["in_corridor"] for r in rs),
                "trials": len(rs),
                "exit_reasons": [r["exit_reason"] for r in rs],
                "release_heading_deg": headings[(controller, wind)],
            }
        )
    return out


def arena_with_takeoff(mode: TakeoffMode, heading_deg: float = 0.0) -> Arena:
    """The paper's arena with the take-off `mode` ("hold" or "controlled") and the releaser
    turned to `heading_deg`."""
    arena = paper_arena()
    release = dataclasses.replace(arena.release, takeoff_mode=mode, heading_deg=heading_deg)
    return dataclasses.replace(arena, release=release)


def uniform_winds(speed_mps: float, step_deg: float, directory: Path) -> list[str]:
    """Wind files of a steady `speed_mps` towards every `step_deg` from +x, written to
    `directory` and named like examples/winds/ (`uniform-0.7-to-090`)."""
    paths = []
    for towards in np.arange(0.0, 360.0 - 1e-9, step_deg):
        name = f"uniform-{speed_mps:g}-to-{towards:03.0f}"
        angle = np.radians(towards)
        north, east = speed_mps * np.cos(angle), speed_mps * np.sin(angle)
        path = directory / f"{name}.toml"
        path.write_text(
            f'name = "{name}"\n[[uniform]]\nvelocity_ned_mps = [{north:.6f}, {east:.6f}, 0.0]\n',
            encoding="utf-8",
        )
        paths.append(str(path))
    return paths


def _around(text: str) -> tuple[float, float]:
    try:
        parts = [float(v) for v in text.split(",")]
    except ValueError:
        parts = []
    if len(parts) == 1:
        parts.append(5.0)
    if len(parts) != 2 or not (parts[0] > 0 and 0 < parts[1] <= 180):
        raise argparse.ArgumentTypeError(f"SPEED > 0 m/s[,STEP in (0, 180] degrees]: {text!r}")
    return parts[0], parts[1]


def _release_heading(text: str) -> str:
    if text == "into-wind":
        return text
    try:
        ok = -90.0 <= float(text) <= 90.0
    except ValueError:
        ok = False
    if not ok:
        raise argparse.ArgumentTypeError(f"a heading in degrees within ±90, or into-wind: {text!r}")
    return text


def heading_for(option: str, wind: str) -> float:
    """`--release-heading`: a number of degrees, or "into-wind": `release_heading_deg` of the
    wind's mean at the releaser."""
    if option != "into-wind":
        return float(option)
    return release_suggestion(OracleWindMap.of(wind), paper_arena())["heading_deg"]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m station.experiments.track_bench")
    p.add_argument("--controllers", default="pid,mhe-mpc,mhe-mpc-track,mhe-mpc-map")
    p.add_argument("--winds", default="calm,headwind-1.0,crosswind-1.0")
    p.add_argument("--wind-file", action="append", default=[], metavar="F")
    p.add_argument("--trials", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--takeoff", choices=TAKEOFF_MODES, default="hold")
    p.add_argument("--release-heading", type=_release_heading, default="0", metavar="DEG|into-wind")
    p.add_argument("--around", type=_around, default=None, metavar="SPEED[,STEP]")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    controllers = catalogue.parse_names(args.controllers, "--controllers")
    with tempfile.TemporaryDirectory(prefix="track-bench-") as tmp:
        winds = [w for w in args.winds.split(",") if w] + args.wind_file
        if args.around is not None:
            speed, step = args.around
            winds += uniform_winds(speed, step, Path(tmp))
        return _run(args, controllers, winds)


def _run(args: argparse.Namespace, controllers: list[str], winds: list[str]) -> int:
    specs = [
        spec
        for w in winds
        for spec in plan(
            controllers, [w], args.trials, args.seed,
            arena=arena_with_takeoff(args.takeoff, heading_for(args.release_heading, w)),
        )
    ]  # fmt: skip
    with ProcessPoolExecutor(args.jobs) as pool:
        results = list(pool.map(fly, specs, chunksize=max(1, args.trials)))
    table = rows(specs, results)
    if args.json:
        report = {"rows": table, "trials": args.trials, "seed": args.seed}
        report["release_heading"] = args.release_heading
        json.dump(report | {"takeoff_mode": args.takeoff}, sys.stdout)
        sys.stdout.write("\n")
        return 0
    print(f"{'controller':15s} {'wind':26s} {'|y_f| mean':>10s} {'max':>6s} {'RMSE y':>7s} "
          f"{'alt_f':>6s} {'max|ψ|':>7s} {'end+corr':>8s} {'release':>7s}")  # fmt: skip
    for r in table:
        print(
            f"{r['controller']:15s} {r['wind']:26s} {r['final_abs_y_mean_m']:10.3f} "
            f"{r['final_abs_y_max_m']:6.3f} {r['rmse_y_m']:7.3f} "
            f"{r['final_altitude_mean_m']:6.2f} {r['max_abs_psi_deg']:7.1f} "
            f"{r['reached_end_in_corridor']:>4d}/{r['trials']} {r['release_heading_deg']:+7.1f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
