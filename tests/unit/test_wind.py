"""Wind fields: the fan's plane jet (scale, attenuation, width, turbulence) and scenario names."""

from __future__ import annotations

import numpy as np
import pytest

from sim_device.wind import (
    SCENARIOS,
    FanJet,
    UniformWind,
    WindScenarioError,
)
from station.simulation.winds import wind_field


def _at(x, y=0.0, height=1.5):
    return np.array([x, y, -height])


@pytest.mark.parametrize("speed", [0.5, 1.0])
def test_fans_give_the_nominal_speed_2_m_in_front_at_1_5_m_height(speed):
    # The jets at their nominal speed (the named settings are calibrated: test_fan_calibration).
    head = wind_field(f"headwind-{speed}-uncalibrated")
    cross = wind_field(f"crosswind-{speed}-uncalibrated")
    np.testing.assert_allclose(head.mean_wind_at(_at(4.0)), [-speed, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(cross.mean_wind_at(_at(3.0, 0.0)), [0.0, speed, 0.0], atol=1e-12)


def test_jet_attenuates_widens_and_stays_a_bar():
    fan = wind_field("headwind-1.0")
    speeds = [-fan.mean_wind_at(_at(6.0 - s))[0] for s in (1.0, 2.0, 4.0, 8.0)]
    assert speeds == sorted(speeds, reverse=True)
    # Beyond the core the centreline speed falls as 1/sqrt(distance) (the soft vertical edges
    # of the slot take a further 0.02 %).
    assert speeds[3] / speeds[2] == pytest.approx(np.sqrt(4.0 / 8.0), rel=1e-3)
    # Width grows with distance: the same 0.4 m offset keeps more of the speed further out.
    near = fan.mean_wind_at(_at(5.0, 0.4))[0] / fan.mean_wind_at(_at(5.0))[0]
    far = fan.mean_wind_at(_at(2.0, 0.4))[0] / fan.mean_wind_at(_at(2.0))[0]
    assert near < far < 1.0
    # A bar: nothing far to the side, above the slot, or behind the fan.
    assert abs(fan.mean_wind_at(_at(4.0, 1.5))[0]) < 1e-3
    assert abs(fan.mean_wind_at(_at(4.0, 0.0, 3.0))[0]) < 1e-3
    assert np.all(fan.wind_at(_at(7.0), 1.0) == 0.0)


def test_turbulence_grows_downstream_is_time_correlated_and_repeatable():
    fan = wind_field("headwind-1.0", seed=4)
    times = np.arange(0.0, 120.0, 0.05)

    def series(x):
        return np.array([fan.wind_at(_at(x), t) for t in times])

    near, far = series(5.6), series(1.0)
    intensity_near = near[:, 0].std() / abs(near[:, 0].mean())
    intensity_far = far[:, 0].std() / abs(far[:, 0].mean())
    assert intensity_near < 0.06 < 0.15 < intensity_far
    # Gusts are smooth: consecutive 50 ms samples are strongly correlated.
    fluctuation = far[:, 0] - far[:, 0].mean()
    assert np.corrcoef(fluctuation[:-1], fluctuation[1:])[0, 1] > 0.9
    again = wind_field("headwind-1.0", seed=4)
    other = wind_field("headwind-1.0", seed=5)
    assert np.array_equal(again.wind_at(_at(1.0), 3.3), fan.wind_at(_at(1.0), 3.3))
    assert not np.allclose(other.wind_at(_at(1.0), 3.3), fan.wind_at(_at(1.0), 3.3))


def test_scenario_names_parse_and_errors_say_what_was_expected():
    assert isinstance(wind_field("calm"), UniformWind)
    assert isinstance(wind_field("crosswind-0.5"), FanJet)
    uniform = wind_field("uniform:-0.5,0.2,0")
    np.testing.assert_allclose(uniform.wind_at(_at(0.0), 0.0), [-0.5, 0.2, 0.0])
    for name in SCENARIOS:
        if ":" not in name:
            wind_field(name)
    with pytest.raises(WindScenarioError, match="unknown wind scenario 'headwind-2'.*known: calm"):
        wind_field("headwind-2")
    with pytest.raises(WindScenarioError, match="expected uniform:vx,vy,vz"):
        wind_field("uniform:1,2")
    with pytest.raises(WindScenarioError, match="expected uniform:vx,vy,vz"):
        wind_field("uniform:1,nan,0")


def test_the_symbolic_mean_field_is_the_plants_mean_field():
    # station/problems/flight_bound.py optimises against this expression; it must be the same field.
    import casadi as ca

    rng = np.random.default_rng(3)
    p = ca.SX.sym("p", 3)
    for fan in (wind_field("crosswind-1.0"), wind_field("headwind-0.5")):
        expression = ca.Function("w", [p], [ca.vertcat(*fan.mean_wind_expression(p, ca))])
        points = np.column_stack(
            [rng.uniform(-1, 8, 300), rng.uniform(-3, 3, 300), rng.uniform(-2.5, -0.2, 300)]
        )
        points[:5] = [fan.position_ned_m] * 5  # at the outlet, and behind it below
        points[1, 0] -= 0.5 * fan.direction_ned[0] + 1e-3
        points[1, 1] -= 0.5 * fan.direction_ned[1] + 1e-3
        for point in points:
            numeric = fan.mean_wind_at(point)
            symbolic = np.asarray(expression(point)).ravel()
            np.testing.assert_allclose(symbolic, numeric, rtol=1e-12, atol=1e-15)
        assert np.abs([fan.mean_wind_at(q) for q in points]).max() > 0.2  # not all zero
