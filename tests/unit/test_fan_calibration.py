"""The emulated fans calibrated to what the paper's MHE saw (station/simulation/winds.py), the
uncalibrated jets kept by name, and the steady part of a wind field the wind map is judged on."""

from __future__ import annotations

import numpy as np
import pytest

from sim_device.wind import FanJet, Gust, UniformWind, WindScenarioError, WindSum
from station.simulation.winds import (
    CALIBRATED_SPEED_MPS,
    PAPER_PROBE,
    UNCALIBRATED,
    mean_wind_at,
    probe_mean_mps,
    scenarios,
    wind_field,
)


@pytest.mark.parametrize("name", sorted(PAPER_PROBE))
def test_each_setting_gives_the_papers_wind_at_the_probe(name):
    _, paper_mps = PAPER_PROBE[name]
    assert probe_mean_mps(name) == pytest.approx(paper_mps, abs=0.01)


@pytest.mark.parametrize("name", sorted(CALIBRATED_SPEED_MPS))
def test_the_uncalibrated_jet_is_the_nominal_one(name):
    jet = wind_field(name + UNCALIBRATED, seed=3)
    assert isinstance(jet, FanJet)
    assert jet.nominal_speed_mps == float(name.rsplit("-", 1)[1])
    calibrated = wind_field(name, seed=3)
    assert isinstance(calibrated, FanJet)
    assert calibrated.nominal_speed_mps == CALIBRATED_SPEED_MPS[name]
    assert calibrated.position_ned_m == jet.position_ned_m


def test_the_calibration_moved_the_fans_that_disagreed():
    moved = {
        n for n in PAPER_PROBE if abs(probe_mean_mps(n + UNCALIBRATED) - PAPER_PROBE[n][1]) > 0.02
    }
    assert moved == {"crosswind-0.5", "headwind-0.5", "headwind-1.0"}


def test_the_names_are_listed_and_unknown_ones_refused():
    names = scenarios()
    assert "crosswind-1.0-uncalibrated" in names and "calm" in names
    with pytest.raises(WindScenarioError, match="crosswind-1.0-uncalibrated"):
        wind_field("crosswind-2.0")
    with pytest.raises(WindScenarioError, match="uniform"):
        wind_field("uniform:1,2")


def test_the_steady_part_leaves_out_turbulence_and_gusts_in_time():
    jet = wind_field("crosswind-1.0", seed=5)
    p = np.array([[3.0, 0.0, -1.5], [2.5, 0.3, -1.2]])
    field = WindSum((jet, UniformWind((0.1, 0.0, 0.0)), Gust((0.0, 2.0, 0.0), (0.0, 1.0))))
    steady = mean_wind_at(field, p)
    expected = np.array([jet.mean_wind_at(q) for q in p]) + [0.1, 0.0, 0.0]
    assert np.allclose(steady, expected)
    turbulent = np.array([jet.wind_at(q, 0.7) for q in p])
    assert not np.allclose(turbulent, expected - [0.1, 0.0, 0.0], atol=1e-3)
