"""Wind maps from flights: the MHE's estimates of flown flights (lockstep flights, flight logs)
into the arena's wind map (station/estimation/wind_map.py), and the map's error against the true
wind where the flights went.

The samples are the ticks the controller commanded (after the take-off, whose large angle of
attack leaves the MHE's estimate off, MODEL.md) with an estimate, the first `SETTLE_S` of them
left out too while the MHE's horizon fills. The error of a map along a flight is taken at the same
ticks, against the true wind's steady part where the wind scenario is known (a map cannot learn
the turbulence of one flight, and should not), else against the true wind the flight recorded
(a simulated one's log has it), else there is none (a real flight).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from station.common.errors import UserError
from station.common.lifecycle import WindField
from station.estimation.wind_map import WindMap
from station.experiments.series import FlightSeries, series_of_log_file
from station.params.arena import Arena, release_heading_deg
from station.simulation.winds import WindScenarioError, mean_wind_at, wind_field

SETTLE_S = 0.5
"""Controlled ticks left out at the start: the MHE's horizon filling after the take-off."""
ESTIMATE_LAG_S = 0.25
"""Each estimate is placed where the vehicle was this long before it: the MHE holds the wind
constant over its horizon (20 ticks of 25 ms, station/problems/ocp.py), so its estimate is the
wind of the horizon's stretch of path, centred half a horizon back. Placed at the estimate's own
tick instead, the map's error along the flown paths nearly doubles in the crosswind jet
(docs/experiments.md, Arena wind map)."""

Truth = Callable[[np.ndarray], np.ndarray]


def map_ticks(series: FlightSeries) -> np.ndarray:
    """The ticks (indices) a map learns from and is judged at."""
    controlled = np.flatnonzero(series.controlled)
    if not len(controlled):
        return controlled
    start = series.t_s[controlled[0]] + SETTLE_S
    ticks = controlled[series.t_s[controlled] >= start]
    return ticks[np.isfinite(series.wind_hat_ned_mps[ticks]).all(axis=1)]


def add_flight(wind_map: WindMap, series: FlightSeries, source: str) -> int:
    """Adds a flight's MHE estimates to the map; the number of samples added."""
    ticks = map_ticks(series)
    wind_map.add_samples(
        estimate_positions(series, ticks), series.wind_hat_ned_mps[ticks], source=source
    )
    return len(ticks)


def estimate_positions(series: FlightSeries, ticks: np.ndarray) -> np.ndarray:
    """Where the estimates of these ticks belong (`ESTIMATE_LAG_S` back along the path)."""
    t = series.t_s[ticks] - ESTIMATE_LAG_S
    return np.stack([np.interp(t, series.t_s, series.p_ned_m[:, i]) for i in range(3)], axis=1)


def scenario_truth(scenario: str, arena: Arena | None = None) -> Truth:
    """The steady part of a wind scenario (a name or a wind file) as a function of position;
    UserError if the scenario is unknown."""
    try:
        field = wind_field(scenario, 0, arena)
    except WindScenarioError as exc:
        raise UserError(str(exc)) from None
    return lambda p: mean_wind_at(field, p)


def map_error(
    wind_map: WindMap, series: FlightSeries, truth: Truth | None = None
) -> dict[str, Any] | None:
    """{"rms_mps", "mean_mps", "max_mps", "points", "against"} of |map − true wind| at the ticks
    of a flight (`map_ticks`): against `truth` (steady), else the flight's recorded true wind;
    None when there is neither or no tick."""
    ticks = map_ticks(series)
    if not len(ticks):
        return None
    p = series.p_ned_m[ticks]
    if truth is not None:
        true, against = truth(p), "steady"
    elif series.wind_true_ned_mps is not None:
        true, against = series.wind_true_ned_mps[ticks], "recorded"
    else:
        return None
    ok = np.isfinite(true).all(axis=1)
    if not ok.any():
        return None
    err = np.linalg.norm(wind_map.wind_at(p[ok]) - true[ok], axis=1)
    return {
        "rms_mps": float(np.sqrt(np.mean(err**2))),
        "mean_mps": float(np.mean(err)),
        "max_mps": float(np.max(err)),
        "points": int(ok.sum()),
        "against": against,
    }


def pooled_error(
    wind_map: WindMap, flights: Sequence[FlightSeries], truth: Truth | None = None
) -> dict[str, Any] | None:
    """`map_error` over several flights' ticks together (weighted by their points)."""
    parts = [e for e in (map_error(wind_map, s, truth) for s in flights) if e is not None]
    if not parts:
        return None
    points = sum(e["points"] for e in parts)
    return {
        "rms_mps": float(np.sqrt(sum(e["rms_mps"] ** 2 * e["points"] for e in parts) / points)),
        "mean_mps": float(sum(e["mean_mps"] * e["points"] for e in parts) / points),
        "max_mps": max(e["max_mps"] for e in parts),
        "points": points,
        "against": parts[0]["against"],
    }


def fit_logs(
    paths: Sequence[str | Path], arena: Arena, base: WindMap | None = None
) -> tuple[WindMap, list[dict[str, Any]], list[FlightSeries]]:
    """The map of flight logs (MCAP, station/runtime/flight_log.py), added to `base` (else an
    empty map of `arena`), per log {"log", "samples", "source" (truth|mocap)}, and the flights
    read; UserError for
    a log that cannot be read or holds no flight, or a base map of another arena."""
    wind_map = base.copy() if base is not None else WindMap.empty(arena)
    if wind_map.arena != arena.name:
        raise UserError(
            f"the wind map was learned in arena {wind_map.arena!r}, these flights are in "
            f"{arena.name!r}: clear it or give its arena"
        )
    flights: list[FlightSeries] = []
    rows = []
    for path in paths:
        series = series_of_log_file(path)
        flights.append(series)
        n = add_flight(wind_map, series, str(path))
        rows.append({"log": str(path), "samples": n, "source": series.source})
    return wind_map, rows, flights


def map_summary(wind_map: WindMap, min_confidence: float = 0.5) -> dict[str, Any]:
    """{"arena", "flights", "sources", "samples", "cell_m", "sigma_m", "shape", "extent_ned_m"
    [low, high], "known_cells" (confidence ≥ min_confidence), "known_extent_ned_m" (their bounding
    box, None if none), "mean_wind_mps", "max_wind_mps" (speed over the known cells, None if
    none), "min_confidence"}."""
    centres, winds = wind_map.known_cells(min_confidence)
    speed = np.linalg.norm(winds, axis=1)
    known = len(centres) > 0
    return {
        "arena": wind_map.arena,
        "flights": wind_map.flights,
        "sources": list(wind_map.sources),
        "samples": wind_map.samples,
        "cell_m": wind_map.cell_m.tolist(),
        "sigma_m": list(wind_map.sigma_m),
        "shape": list(wind_map.shape),
        "extent_ned_m": list(wind_map.extent_ned_m()),
        "min_confidence": min_confidence,
        "known_cells": int(len(centres)),
        "known_extent_ned_m": [centres.min(axis=0).tolist(), centres.max(axis=0).tolist()]
        if known
        else None,
        "mean_wind_mps": float(speed.mean()) if known else None,
        "max_wind_mps": float(speed.max()) if known else None,
    }


def release_suggestion(
    wind_map: WindField, arena: Arena, min_confidence: float = 0.5
) -> dict[str, Any]:
    """What the map says of the wind at the arena's releaser, and the release heading for it
    (station/params/arena.py, `release_heading_deg`): {"position_ned_m", "wind_ned_mps",
    "confidence", "heading_deg" (None where the map's confidence there is under
    `min_confidence`)}."""
    at = np.array([arena.release.position_ned_m])
    wind = np.asarray(wind_map.wind_at(at), dtype=float).reshape(3)
    confidence = float(np.asarray(wind_map.confidence_at(at)).reshape(-1)[0])
    known = confidence >= min_confidence
    return {
        "position_ned_m": at[0].tolist(),
        "wind_ned_mps": wind.tolist(),
        "confidence": confidence,
        "heading_deg": release_heading_deg(wind) if known else None,
    }


def known_cells_error(
    wind_map: WindMap, truth: Truth, min_confidence: float = 0.5
) -> dict[str, Any] | None:
    """{"rms_mps", "max_mps", "cells"} of |map − truth| over the cells the map knows."""
    centres, winds = wind_map.known_cells(min_confidence)
    if not len(centres):
        return None
    err = np.linalg.norm(winds - truth(centres), axis=1)
    return {
        "rms_mps": float(np.sqrt(np.mean(err**2))),
        "max_mps": float(err.max()),
        "cells": int(len(centres)),
    }
