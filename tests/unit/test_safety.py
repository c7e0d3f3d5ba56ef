"""The safety supervisor (station/flight/safety.py): clamps, vetoes with fallbacks, abort and end
rules."""

from __future__ import annotations

import math

import numpy as np
import pytest

from station.common.lifecycle import SolveStats
from station.flight.safety import SafetyLimits, SafetySupervisor
from station.params.vehicle import arm_command_wire, load_vehicle


@pytest.fixture
def safety() -> SafetySupervisor:
    return SafetySupervisor(load_vehicle("rgblimp-q"), SafetyLimits(hold_ticks=2))


def test_commands_are_clamped_to_the_vehicle_limits(safety):
    u = safety.command([10.0, 1.0, -1.0], SolveStats())
    assert np.array_equal(u, safety.upper * [1, 1, 0] + safety.lower * [0, 0, 1])
    assert safety.clamps == 1 and not safety.vetoes


@pytest.mark.parametrize(
    ("u", "stats", "reason"),
    [
        ([math.nan, 0.0, 0.0], SolveStats(), "non-finite command"),
        ("junk", SolveStats(), "malformed command"),
        ([0.1, 0.0, 0.0], SolveStats(status="max iterations", success=False), "solver failed"),
    ],
)
def test_bad_commands_hold_the_previous_one_then_go_neutral(safety, u, stats, reason):
    good = safety.command([0.09, 0.01, 0.0], SolveStats())
    for _ in range(2):
        assert np.array_equal(safety.command(u, stats), good)
        assert "holding the previous command" in safety.last_veto
    neutral = safety.command(u, stats)
    assert np.array_equal(neutral, safety.neutral) and neutral[0] == safety.lower[0]
    assert "neutral" in safety.last_veto and safety.last_veto.startswith(reason)
    assert safety.vetoes[reason] == 3 and safety.vetoed
    safety.command([0.09, 0.01, 0.0], SolveStats())
    assert not safety.vetoed
    thrust_gf, dx_mm, dy_mm = arm_command_wire(neutral)
    assert dx_mm == dy_mm == 0.0 and thrust_gf >= 0


def test_abort_and_end_rules(safety):
    pose = np.array([1.0, 0.0, -1.5, 0.0, 0.0, 0.0])
    assert not safety.check(pose, 0.01, 0.01).abort
    assert safety.check(pose * [1, 0, 1, 1, 1, 1] + [0, 2.0, 0, 0, 0, 0], 0.01, 0.01).code == (
        "lateral-limit"
    )
    assert safety.check(np.array([1, -2.1, -1.5, 0, 0, 0.0]), 0.01, 0.01).code == "lateral-limit"
    assert safety.check(np.array([1, 0, -4.0, 0, 0, 0.0]), 0.01, 0.01).code == "altitude"
    assert safety.check(pose, 0.6, 0.01).abort.startswith("mocap lost")
    assert (
        safety.check(None, math.inf, 0.01).abort
        == "mocap lost: last pose never received (limit 0.5 s)"
    )
    assert safety.check(pose, 0.01, 1.5).abort.startswith("device link lost")
    assert safety.check(np.array([6.0, 0, -1.0, 0, 0, 0.0]), 0.01, 0.01).end == "arena-end"
    assert safety.check(np.array([3.0, 0, -0.01, 0, 0, 0.0]), 0.01, 0.01).end == "floor"


def test_limits_are_checked():
    with pytest.raises(ValueError, match="altitude_min_m"):
        SafetyLimits(floor_m=5.0)
