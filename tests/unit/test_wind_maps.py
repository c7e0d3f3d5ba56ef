"""Wind maps from flights (station/experiments/wind_maps.py): which ticks, where each estimate
belongs, and the error along a path."""

from __future__ import annotations

import numpy as np

from station.estimation.wind_map import WindMap
from station.experiments.series import FlightSeries
from station.experiments.wind_maps import (
    SETTLE_S,
    add_flight,
    map_error,
    map_ticks,
    scenario_truth,
)

DT_S = 0.025
MHE_LAG_S = 0.25
"""Half the MHE's horizon of 20 ticks of 25 ms."""


def _flight(lag_s: float, y_m: float = 0.0) -> FlightSeries:
    """A straight flight at 0.8 m/s through a crosswind bump at x = 3 m whose estimate lags the
    wind met by `lag_s` (as the MHE's does); the first second is the take-off."""
    t = np.arange(0.0, 7.0, DT_S)
    x = 0.8 * t
    p = np.stack([x, np.full_like(x, y_m), np.full_like(x, -1.5)], axis=1)

    def bump(xs):
        return np.stack(
            [np.zeros_like(xs), np.exp(-((xs - 3.0) ** 2) / 0.18), np.zeros_like(xs)], 1
        )

    hat = bump(0.8 * (t - lag_s))
    controlled = t >= 1.0
    hat[t < 1.0 + 0.1] = np.nan  # nothing before the estimator starts
    return FlightSeries(
        t_s=t, p_ned_m=p, euler_rad=np.zeros_like(p), wind_hat_ned_mps=hat,
        u_si=np.zeros_like(p), controlled=controlled, exit_reason="arena-end",
        wind_true_ned_mps=bump(x),
    )  # fmt: skip


def test_the_map_learns_from_settled_controlled_ticks_only():
    s = _flight(0.0)
    ticks = map_ticks(s)
    assert s.t_s[ticks[0]] >= 1.0 + SETTLE_S - 1e-9
    assert np.all(s.controlled[ticks]) and np.isfinite(s.wind_hat_ned_mps[ticks]).all()


def test_a_lagging_estimate_is_placed_where_its_wind_was_met():
    wind_map = WindMap.empty()
    for y in (-0.1, 0.0, 0.1):
        add_flight(wind_map, _flight(MHE_LAG_S, y), f"y {y}")
    x = np.linspace(2.0, 4.0, 201)
    vy = wind_map.wind_at(np.stack([x, np.zeros_like(x), np.full_like(x, -1.5)], axis=1))[:, 1]
    assert abs(x[np.argmax(vy)] - 3.0) < 0.06  # not 0.2 m downstream, where it was estimated
    err = map_error(wind_map, _flight(0.0))
    assert err is not None and err["against"] == "recorded" and err["rms_mps"] < 0.08


def test_the_error_is_against_the_scenarios_steady_wind_when_given():
    s = _flight(0.0)
    empty = WindMap.empty()
    calm = map_error(empty, s, scenario_truth("calm"))
    jet = map_error(empty, s, scenario_truth("crosswind-1.0"))
    assert calm is not None and calm["rms_mps"] == 0.0 and calm["against"] == "steady"
    assert jet is not None and jet["max_mps"] > 0.5
    no_truth = FlightSeries(**{**s.__dict__, "wind_true_ned_mps": None})
    assert map_error(empty, no_truth) is None
