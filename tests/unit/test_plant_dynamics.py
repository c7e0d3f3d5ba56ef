"""The plant's numpy dynamics: the mass-matrix solve, kinematics, r̄ at δ → 0 and still air."""

from __future__ import annotations

import numpy as np
import pytest

from sim_device import dynamics
from station.params.vehicle import load_vehicle

VEHICLES = ("rgblimp", "rgblimp-q")


def _random_case(rng: np.random.Generator, params):
    x = np.concatenate(
        [
            rng.uniform(-3, 3, 3),
            rng.uniform(-0.6, 0.6, 3),
            rng.uniform(-0.5, 1.2, 3),
            rng.uniform(-0.8, 0.8, 3),
        ]
    )
    if params.arm is not None:
        u = np.array([rng.uniform(0.01, 0.15), *rng.uniform(-0.045, 0.045, 2)])
    else:
        u = np.array([*rng.uniform(0.0, 0.06, 2), rng.uniform(0.065, 0.115)])
    return x, u, rng.uniform(-1, 1, 3)


def _mass_matrix(params, u):
    """The 6x6 matrix of MODEL.md, built directly, to check the plant's block elimination."""
    r_mass = dynamics.moving_mass_position_m(params, u)
    m = params.mass
    m_total = m.hull_mass_kg + m.moving_mass_kg
    l_g = m.hull_mass_kg * np.array(m.hull_com_m) + m.moving_mass_kg * r_mass

    def skew(a):
        return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])

    inertia = np.diag(m.inertia_kgm2) - m.moving_mass_kg * skew(r_mass) @ skew(r_mass)
    return np.block([[m_total * np.eye(3), -skew(l_g)], [skew(l_g), inertia]])


@pytest.mark.parametrize("name", VEHICLES)
def test_at_rest_the_accelerations_solve_mass_matrix_against_gravity_and_thrust(name):
    """With v = ω = 0 and no wind only gravity, buoyancy and thrust act: M·[v̇; ω̇] = their wrench."""
    params = load_vehicle(name)
    rng = np.random.default_rng(1)
    m = params.mass
    g = params.environment.gravity_mps2
    for _ in range(20):
        x, u, _ = _random_case(rng, params)
        x[6:] = 0.0
        xdot = dynamics.derivatives(params, x, u, np.zeros(3))
        down = dynamics.rotation_body_to_ned(x[3:6]).T @ [0.0, 0.0, 1.0]
        r_mass = dynamics.moving_mass_position_m(params, u)
        l_g = m.hull_mass_kg * np.array(m.hull_com_m) + m.moving_mass_kg * r_mass
        if params.arm is not None:
            thrust = np.array([u[0], 0.0, 0.0])
            thrust_moment = np.cross(params.arm.thrust_point_m, thrust)
        else:
            thrust = np.array([u[0] + u[1], 0.0, 0.0])
            spacing = params.gondola.propeller_half_spacing_m
            thrust_moment = np.array([0.0, (u[0] + u[1]) * r_mass[2], (u[0] - u[1]) * spacing])
        force = (m.hull_mass_kg + m.moving_mass_kg - m.buoyancy_kg) * g * down + thrust
        torque = np.cross(l_g, g * down) + thrust_moment
        np.testing.assert_allclose(
            _mass_matrix(params, u) @ xdot[6:], np.concatenate([force, torque]), atol=1e-12
        )


@pytest.mark.parametrize("name", VEHICLES)
def test_position_rate_is_body_velocity_rotated_to_ned(name):
    params = load_vehicle(name)
    x, u, wind = _random_case(np.random.default_rng(2), params)
    xdot = dynamics.derivatives(params, x, u, wind)
    np.testing.assert_allclose(xdot[:3], dynamics.rotation_body_to_ned(x[3:6]) @ x[6:9])
    # A pure yaw of 90° maps body x onto north-east's y.
    r = dynamics.rotation_body_to_ned([0.0, 0.0, np.pi / 2])
    np.testing.assert_allclose(r @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)


def test_still_air_and_standing_still_give_finite_derivatives():
    for name in VEHICLES:
        params = load_vehicle(name)
        xdot = dynamics.derivatives(params, np.zeros(12), np.zeros(3) + [0, 0, 0.08], np.zeros(3))
        assert np.all(np.isfinite(xdot))
        # Heavier than air (net weight > 0): at rest it starts to sink (body z is down).
        assert xdot[8] > 0
    assert dynamics.air_data([0.0, 0.0, 0.0]) == (0.0, 0.0, 0.0)


def test_wind_equal_to_the_ground_velocity_removes_aerodynamics():
    params = load_vehicle("rgblimp-q")
    x = np.zeros(12)
    x[6] = 1.0  # flying north at 1 m/s
    moving_air = dynamics.derivatives(params, x, [0.0, 0.0, 0.0], [1.0, 0.0, 0.0])
    x_still = np.zeros(12)
    at_rest = dynamics.derivatives(params, x_still, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    # Same air-relative state; only ṗ differs.
    np.testing.assert_allclose(moving_air[6:], at_rest[6:], atol=1e-12)


def test_arm_mass_position_has_no_singularity_at_zero_bend():
    arm = load_vehicle("rgblimp-q").arm
    h, length, d = arm.base_depth_m, arm.backbone_length_m, arm.cable_distance_m
    np.testing.assert_allclose(dynamics.arm_mass_position_m(arm, 0.0, 0.0), [0, 0, h + length])
    for delta in (1e-12, 1e-9, 1e-6, 1e-3, 0.02, 0.045):
        # The exact formula of MODEL.md, evaluated where it has no 0/0.
        gamma = delta / d
        expected = [
            length * d / delta * (1 - np.cos(gamma)),
            0.0,
            h + length * d / delta * np.sin(gamma),
        ]
        if delta >= 1e-3:
            np.testing.assert_allclose(
                dynamics.arm_mass_position_m(arm, delta, 0.0), expected, rtol=1e-12, atol=1e-15
            )
        tip = dynamics.arm_mass_position_m(arm, delta * 0.6, -delta * 0.8)
        # The tip stays on the arc: distance from the base is the chord 2·(L/γ)·sin(γ/2).
        chord = length * (np.sinc(gamma / (2 * np.pi)))
        assert np.linalg.norm(tip - [0, 0, h]) == pytest.approx(chord, rel=1e-12)
        assert tip[0] >= 0 and tip[1] <= 0
