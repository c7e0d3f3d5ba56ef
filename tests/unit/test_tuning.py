"""station/experiments/tuning.py: the configurations it draws, the front it keeps, the failures it
reports."""

from __future__ import annotations

import math

from station.experiments.tuning import Outcome, configurations, evaluate, pareto_front
from station.problems.ocp import MpcSettings


def _outcome(index: int, y: float, psi: float, error: str | None = None) -> Outcome:
    return Outcome(index, {}, y, psi, 1.2, 1.6, ("arena-end",), error)


def test_the_front_keeps_exactly_the_configurations_nothing_beats_on_both():
    outcomes = [
        _outcome(0, 0.65, 8.3),
        _outcome(1, 0.45, 30.0),
        _outcome(2, 0.70, 9.0),  # worse than 0 on both
        _outcome(3, 0.65, 8.3),  # a tie with 0: neither beats the other
        _outcome(4, 0.80, 4.0),
        _outcome(5, 0.45, 31.0),  # same |y| as 1, worse |ψ|
        _outcome(6, 0.10, 1.0, error="ValueError()"),  # not flown: never on the front
    ]
    front = pareto_front(outcomes)
    assert [o.index for o in front] == [1, 0, 3, 4]


def test_configurations_start_with_the_papers_are_reproducible_and_all_valid():
    drawn = configurations(50, seed=3)
    assert drawn[0] == {} and len(drawn) == 50
    assert drawn == configurations(50, seed=3)
    assert drawn != configurations(50, seed=4)
    for overrides in drawn[1:]:
        settings = MpcSettings(**overrides)
        assert len(settings.state_weights) == 12 and min(settings.state_weights) >= 0
        assert settings.terminal_cost in ("stage", "lqr") and settings.terminal_scale > 0


def test_a_configuration_that_cannot_be_built_is_reported_not_raised():
    outcome = evaluate(7, {"no_such_setting": 1.0}, "rgblimp-q", "calm", [0])
    assert outcome.index == 7 and "no_such_setting" in outcome.error
    assert math.isnan(outcome.final_abs_y_m) and not outcome.meets(1.0, 90.0)
    assert pareto_front([outcome]) == []


def test_meeting_the_target_needs_both_figures_and_a_flight_to_the_arenas_end():
    assert _outcome(0, 0.30, 4.0).meets(0.35, 5.0)
    assert not _outcome(0, 0.36, 4.0).meets(0.35, 5.0)
    assert not _outcome(0, 0.30, 5.1).meets(0.35, 5.0)
    left = Outcome(0, {}, 0.30, 4.0, 1.2, 1.6, ("arena-end", "lateral-limit"))
    assert not left.meets(0.35, 5.0)
