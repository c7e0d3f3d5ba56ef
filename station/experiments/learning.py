"""The campaign's learning mode (`rgblimp campaign --learn`): the trials of a condition flown in
order, each with the arena's wind map (station/estimation/wind_map.py) built from the condition's
earlier trials, the first with an empty map (or the one given, `--wind-map`), so the learning
curve (final y per trial) shows.

One condition (controller, wind) is one chain, flown in one process in trial order (the chains of
a campaign run side by side on the executor). After each trial its MHE estimates join the map
(station/experiments/wind_maps.py). A controller that ignores the map flies exactly as without
`--learn` (the same seeds, the same flights); the map is then only measured. `mhe-mpc-map`
predicts with it. Each trial reports
the map's error along its own path before it flew (what the controller was given: the map of the
earlier trials) and the error after it joined, along every path flown so far, against the
scenario's steady wind (a map cannot and should not learn one flight's turbulence).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from station.estimation.wind_map import WindMap
from station.experiments.campaign import TrialOutcome, TrialSpec, fly_trial
from station.experiments.wind_maps import add_flight, map_error, pooled_error, scenario_truth


@dataclass(frozen=True)
class LearnedTrial:
    outcome: TrialOutcome
    record: dict[str, Any]
    """{"trial", "seed", "final_y_m", "map_flights" (flights in the map it flew with),
    "map_error_before" and "map_error_after" ({"rms_mps", "mean_mps", "max_mps", "points",
    "against"} or None), "map_samples" (the estimates it added)}."""


def chains(specs: Sequence[TrialSpec]) -> list[tuple[TrialSpec, ...]]:
    """The specs of each (controller, wind), in trial order, in the order first planned."""
    out: dict[tuple[str, str], list[TrialSpec]] = {}
    for spec in specs:
        out.setdefault((spec.controller, spec.wind), []).append(spec)
    return [tuple(sorted(group, key=lambda s: s.trial)) for group in out.values()]


def fly_chain(chain: tuple[TrialSpec, ...], start: WindMap | None = None) -> list[LearnedTrial]:
    """Flies a condition's trials in order, each with the map of the ones before (added to
    `start`, else to an empty map)."""
    if not chain:
        return []
    first = chain[0]
    wind_map = start.copy() if start is not None else WindMap.empty(first.arena)
    truth = scenario_truth(first.wind, first.arena)
    flown = []
    out = []
    for spec in chain:
        flights_before = wind_map.flights
        outcome = fly_trial(spec, wind_map)
        before = map_error(wind_map, outcome.series, truth)
        samples = add_flight(
            wind_map, outcome.series, f"{spec.controller} {spec.wind} {spec.trial}"
        )
        flown.append(outcome.series)
        record = {
            "trial": spec.trial,
            "seed": spec.seed,
            "final_y_m": float(outcome.series.y_m[-1]) if len(outcome.series.t_s) else None,
            "map_flights": flights_before,
            "map_error_before": before,
            "map_error_after": pooled_error(wind_map, flown, truth),
            "map_samples": samples,
        }
        out.append(LearnedTrial(outcome, record))
    return out
