"""A wrong map does no harm (issue 13), measured: a wind map learned in one wind, flown in others.

For each campaign seed, the map is learned as `rgblimp campaign --learn` learns it: `--learn`
flights of `mhe-mpc-map` in `--map-wind` (crosswind-1.0 by default), each with the map of the
earlier ones, the first with an empty map (station/experiments/learning.py); or, with `--oracle`,
it is the true mean wind of `--map-wind` (station/experiments/oracle_map.py). Then every wind
flown (`--winds`, `--wind-file`: the fan off, the fan moved) is flown by `mhe-mpc-map` with that
map (fixed: nothing learned during these flights) and by `mhe-mpc-track` (the same controller
without a map), the campaign's trials 0 to `--trials` − 1 of the seed (the same seeds, release
jitter and lockstep flights, so the two controllers meet the same gusts from the same start).
The map's own wind is flown too: the right map, for comparison.

Per flown wind, over every seed and trial: the mean final |y| and RMSE y of both, the ratio of
the means (map over no map) and whether the target holds: at most `TOLERANCE` (1.1: no worse by
more than 10 %) where the map is wrong.

    rgblimp wrong-map [--map-wind crosswind-1.0] [--learn 5] [--oracle] [--winds calm]
        [--wind-file F ...] [--trials 5] [--seeds 0,1,2,3,4] [--jobs 2] [--json]

(station/commands/wrong_map.py reads the command line and prints this module's report.)

JSON: {"map_wind", "map" ("learned" | "oracle"), "learn_flights", "trials", "seeds", "rows":
[{"wind", "wrong_map" (bool), "map_final_abs_y_m" and "track_final_abs_y_m" (per flight, seed
by seed), "map_final_abs_y_mean_m", "track_final_abs_y_mean_m", "ratio", "map_rmse_y_m",
"track_rmse_y_m" (means), "holds" (None for the right map)}]} (docs/experiments.md, Arena wind
map).
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from station.common.lifecycle import WindField
from station.estimation.wind_map import WindMap
from station.experiments.campaign import fly_spec, fly_trial, plan
from station.experiments.oracle_map import OracleWindMap
from station.experiments.wind_maps import add_flight
from station.simulation.winds import scenario_label

TOLERANCE = 1.1
MAP, TRACK = "mhe-mpc-map", "mhe-mpc-track"


@dataclass(frozen=True)
class SeedJob:
    seed: int
    map_wind: str
    learn_flights: int
    oracle: bool
    winds: tuple[str, ...]
    trials: int


def learned_map(map_wind: str, flights: int, seed: int) -> WindMap:
    """The map after `flights` learning flights of `mhe-mpc-map` in `map_wind`, each with the
    map of the earlier ones (the campaign's trials 0 to flights − 1 of `seed`, as
    `campaign --learn` flies them)."""
    specs = plan([MAP], [map_wind], flights, seed)
    wind_map = WindMap.empty(specs[0].arena)
    for spec in specs:
        outcome = fly_trial(spec, wind_map)
        add_flight(wind_map, outcome.series, f"{spec.controller} {spec.wind} {spec.trial}")
    return wind_map


def fly_seed(job: SeedJob) -> dict[str, dict[str, list[float]]]:
    """One seed: its map, then every wind flown with it and without; per wind the final |y|
    and RMSE y of each flight of both."""
    wind_map: WindField = (
        OracleWindMap.of(job.map_wind)
        if job.oracle
        else learned_map(job.map_wind, job.learn_flights, job.seed)
    )
    out: dict[str, dict[str, list[float]]] = {}
    for wind in job.winds:
        cell: dict[str, list[float]] = {}
        for controller, given in ((MAP, wind_map), (TRACK, None)):
            finals, rmses = [], []
            for spec in plan([controller], [wind], job.trials, job.seed):
                m = fly_spec(spec, given).metrics
                finals.append(abs(m.final_y_m))
                rmses.append(m.rmse_y_m)
            cell[f"{controller}:final"], cell[f"{controller}:rmse"] = finals, rmses
        out[wind] = cell
    return out


def rows(map_wind: str, results: list[dict[str, dict[str, list[float]]]]) -> list[dict[str, Any]]:
    """One row per wind flown (the seeds' flights together)."""
    out = []
    for wind in results[0]:
        flights = {k: [v for r in results for v in r[wind][k]] for k in results[0][wind]}
        a, b = (float(np.mean(flights[f"{c}:final"])) for c in (MAP, TRACK))
        wrong = scenario_label(wind) != scenario_label(map_wind)
        ratio = a / b if b > 0 else (1.0 if a == 0 else float("inf"))
        out.append(
            {
                "wind": scenario_label(wind),
                "wrong_map": wrong,
                "map_final_abs_y_m": flights[f"{MAP}:final"],
                "track_final_abs_y_m": flights[f"{TRACK}:final"],
                "map_final_abs_y_mean_m": a,
                "track_final_abs_y_mean_m": b,
                "ratio": ratio,
                "map_rmse_y_m": float(np.mean(flights[f"{MAP}:rmse"])),
                "track_rmse_y_m": float(np.mean(flights[f"{TRACK}:rmse"])),
                "holds": bool(ratio <= TOLERANCE) if wrong else None,
            }
        )
    return out


def measure(
    map_wind: str,
    learn: int,
    oracle: bool,
    winds: list[str],
    trials: int,
    seeds: list[int],
    jobs: int,
) -> dict[str, Any]:
    """The report (the module's JSON) of the map of `map_wind` flown in `winds` (and in its own
    wind, added if not there), over `seeds` and `trials`, on `jobs` processes."""
    winds = list(winds)
    if scenario_label(map_wind) not in [scenario_label(w) for w in winds]:
        winds.append(map_wind)  # the right map, for comparison
    seed_jobs = [SeedJob(s, map_wind, learn, oracle, tuple(winds), trials) for s in seeds]
    with ProcessPoolExecutor(max(1, min(jobs, len(seed_jobs)))) as pool:
        results = list(pool.map(fly_seed, seed_jobs))
    return {
        "map_wind": scenario_label(map_wind),
        "map": "oracle" if oracle else "learned",
        "learn_flights": 0 if oracle else learn,
        "trials": trials,
        "seeds": seeds,
        "rows": rows(map_wind, results),
    }


def print_report(report: dict[str, Any]) -> None:
    """The report as a table, a row per wind flown, with the target's verdict."""
    source = (
        "its true mean wind"
        if report["map"] == "oracle"
        else f"learned from {report['learn_flights']} flights"
    )
    seeds = ",".join(str(s) for s in report["seeds"])
    print(f"map of {report['map_wind']} ({source}), seeds {seeds}, {report['trials']} trials each")
    print(f"{'wind flown':26s} {'|y_f| map':>9s} {'no map':>7s} {'ratio':>6s} "
          f"{'RMSE y map':>10s} {'no map':>7s}  target")  # fmt: skip
    for r in report["rows"]:
        verdict = "right map" if r["holds"] is None else ("holds" if r["holds"] else "MISSED")
        print(
            f"{r['wind']:26s} {r['map_final_abs_y_mean_m']:9.3f} "
            f"{r['track_final_abs_y_mean_m']:7.3f} {r['ratio']:6.2f} {r['map_rmse_y_m']:10.3f} "
            f"{r['track_rmse_y_m']:7.3f}  {verdict}"
        )
