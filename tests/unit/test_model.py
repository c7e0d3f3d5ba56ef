"""The controller's CasADi model: the arm geometry, and the paper's steady-flight checks."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from station.model.dynamics import NX, VehicleModel
from station.params.vehicle import GF_TO_N, load_vehicle


@pytest.fixture(scope="module")
def q_model():
    return VehicleModel(load_vehicle("rgblimp-q"), saturate=False)


def _r_bar(model, dx, dy):
    u = ca.SX.sym("u", 3)
    fn = ca.Function("r", [u], [model.moving_mass_position(u)])
    return np.array(fn([0.0, dx, dy])).ravel()


def test_arm_at_neutral_hangs_straight_down(q_model):
    arm = q_model.params.arm
    np.testing.assert_allclose(
        _r_bar(q_model, 0, 0), [0, 0, arm.base_depth_m + arm.backbone_length_m]
    )


@pytest.mark.parametrize("dx,dy", [(0.01, 0.0), (0.03, -0.02), (-0.045, 0.045), (1e-4, 0.0)])
def test_arm_series_matches_the_closed_form(q_model, dx, dy):
    arm = q_model.params.arm
    d, length, h = arm.cable_distance_m, arm.backbone_length_m, arm.base_depth_m
    delta = np.hypot(dx, dy)
    gamma = delta / d
    exact = np.array([0, 0, h]) + length * d / delta**2 * np.array(
        [dx * (1 - np.cos(gamma)), dy * (1 - np.cos(gamma)), delta * np.sin(gamma)]
    )
    np.testing.assert_allclose(_r_bar(q_model, dx, dy), exact, rtol=1e-7, atol=1e-12)


def test_derivatives_are_finite_at_zero_deflection_and_zero_airspeed():
    model = VehicleModel(load_vehicle("rgblimp-q"), saturate=True)
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", 3)
    jac = ca.Function("j", [x, u], [ca.jacobian(model.f(x, u, ca.DM.zeros(3)), ca.vertcat(x, u))])
    value = np.array(jac(np.zeros(NX), [0.1, 0.0, 0.0]))
    assert np.all(np.isfinite(value))


def _steady(model, u, seconds=30.0):
    step = model.discrete(0.025)
    x = np.zeros(NX)
    x[2], x[6] = -1.5, 0.5
    for _ in range(int(seconds / 0.025)):
        previous, x = x, np.array(step(x, u, [0, 0, 0])).ravel()
    climb_mps = -(x[2] - previous[2]) / 0.025
    return x, climb_mps


def test_paper_vehicle_steady_flight_matches_model_md(q_model):
    f = 10 * GF_TO_N
    x, climb = _steady(q_model, [f, 0, 0])
    assert np.linalg.norm(x[6:9]) == pytest.approx(1.0, abs=0.1)
    assert np.degrees(np.arctan2(x[8], x[6])) == pytest.approx(4.0, abs=1.0)
    assert 0 < climb < 0.15
    _, climb_levelled = _steady(q_model, [f, 0.015, 0])
    assert abs(climb_levelled) < abs(climb) / 5
    x15, _ = _steady(q_model, [f, 0, 0.015])
    assert np.degrees(x15[3]) == pytest.approx(7.0, abs=1.5)
    assert np.degrees(x15[11]) == pytest.approx(17.0, abs=3.0)
    x30, _ = _steady(q_model, [f, 0, 0.030])
    assert np.degrees(x30[3]) == pytest.approx(12.0, abs=1.5)
    assert np.degrees(x30[11]) == pytest.approx(28.0, abs=4.0)


def test_saturation_limits_what_the_controller_sees():
    params = load_vehicle("rgblimp-q")
    free, clipped = VehicleModel(params, saturate=False), VehicleModel(params, saturate=True)
    x = np.zeros(NX)
    x[6], x[8] = 0.5, 0.8  # α ≈ 58°, far outside the fits
    u = [0.1, 0, 0]

    def both():
        return [np.array(m.f(x, u, [0, 0, 0])).ravel() for m in (free, clipped)]

    assert not np.allclose(*both())
    x[8] = 0.05  # α ≈ 6°, inside: the two agree up to the speed regularisation
    np.testing.assert_allclose(*both(), rtol=1e-5)
