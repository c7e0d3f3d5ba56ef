"""The Plant: integration accuracy, repeatability, actuators, releaser hold, bad values."""

from __future__ import annotations

import numpy as np
import pytest

from firmware_protocol.units import GF_TO_N
from sim_device.actuators import IDEAL_ACTUATORS, ActuatorParams
from sim_device.plant import Plant, PlantError
from station.params.vehicle import load_vehicle
from station.simulation.winds import wind_field


@pytest.fixture(scope="module")
def params_q():
    return load_vehicle("rgblimp-q")


def _start():
    x0 = np.zeros(12)
    x0[2] = -1.5
    x0[6] = 0.5
    return x0


def _fly(params, *, substep, wind="headwind-1.0", seed=3):
    """10 s of flight with moving commands at the controller's 25 ms, in turbulent fan wind."""
    plant = Plant(
        params,
        _start(),
        wind=wind_field(wind, seed=seed),
        max_substep_s=substep,
    )
    for k in range(400):
        plant.command([10 * GF_TO_N, 0.02 * np.sin(k * 0.05), 0.03 * np.cos(k * 0.03)])
        plant.step(0.025)
    return plant


def test_halving_the_step_moves_a_10_s_flight_by_under_a_millimetre(params_q):
    # 12.5 ms is coarser than the default substep; 2 and 4 substeps per 25 ms tick.
    coarse = _fly(params_q, substep=0.0125).state
    fine = _fly(params_q, substep=0.00625).state
    change_m = np.linalg.norm(coarse[:3] - fine[:3])
    print(f"halving the substep 12.5 -> 6.25 ms moves the 10 s end point by {change_m:.2e} m")
    assert np.linalg.norm(coarse[:3]) > 3.0  # it really flew
    assert change_m < 1e-3


def test_same_seed_same_run_other_seed_other_run(params_q):
    a = _fly(params_q, substep=0.0125, seed=7)
    b = _fly(params_q, substep=0.0125, seed=7)
    c = _fly(params_q, substep=0.0125, seed=8)
    assert np.array_equal(a.state, b.state)
    assert np.linalg.norm(a.state[:3] - c.state[:3]) > 1e-3


def test_actuators_lag_and_rate_limit_then_settle(params_q):
    settings = ActuatorParams(
        thrust_time_constant_s=0.1, mass_time_constant_s=0.1, mass_rate_limit_mps=0.1
    )
    plant = Plant(params_q, _start(), u0=[0.05, 0.0, 0.0], actuator_params=settings)
    plant.command([0.1, 0.04, 0.0])
    plant.step(0.1)
    thrust, delta_x, _ = plant.applied_inputs
    # One time constant: 63 % of the thrust step; the mass is rate-limited to 100 mm/s.
    assert thrust == pytest.approx(0.05 + 0.05 * (1 - np.exp(-1)), rel=1e-4)
    assert delta_x == pytest.approx(0.01, rel=1e-3)
    plant.step(2.0)
    np.testing.assert_allclose(plant.applied_inputs, [0.1, 0.04, 0.0], atol=1e-6)


def test_commands_are_clamped_to_the_vehicle_limits(params_q):
    plant = Plant(params_q, _start(), actuator_params=IDEAL_ACTUATORS)
    # Before any command: least thrust, arm straight.
    np.testing.assert_allclose(plant.applied_inputs, [1 * GF_TO_N, 0.0, 0.0])
    plant.command([1.0, -0.2, 0.01])
    np.testing.assert_allclose(plant.applied_inputs, [15 * GF_TO_N, -0.045, 0.01])
    np.testing.assert_allclose(plant.requested_inputs, [1.0, -0.2, 0.01])
    original = Plant(load_vehicle("rgblimp"), np.zeros(12), actuator_params=IDEAL_ACTUATORS)
    np.testing.assert_allclose(original.applied_inputs, [0.0, 0.0, 0.0747])
    original.command([0.0, 1.0, 0.5])
    np.testing.assert_allclose(original.applied_inputs, [0.0, 6.2 * GF_TO_N, 0.115])


def test_held_in_the_releaser_the_pose_stays_and_actuators_spin_up(params_q):
    x0 = _start()
    x0[5] = 0.3
    plant = Plant(params_q, x0, u0=[0.0098, 0, 0], held=True)
    plant.command([0.098, 0.0, 0.0])
    plant.step(1.0)
    assert plant.held
    np.testing.assert_array_equal(plant.state[:6], x0[:6])
    np.testing.assert_array_equal(plant.state[6:], 0.0)
    assert plant.applied_inputs[0] > 0.097
    plant.release()
    plant.step(1.0)
    assert plant.state[0] > 0.05  # released with 10 gf: it moves forward
    plant.hold(x0)
    np.testing.assert_array_equal(plant.state[6:], 0.0)


def test_non_finite_values_are_rejected_with_a_readable_error(params_q):
    bad = _start()
    bad[4] = np.nan
    with pytest.raises(PlantError, match="initial state: element 4 is nan"):
        Plant(params_q, bad)
    plant = Plant(params_q, _start())
    with pytest.raises(PlantError, match="input: element 1 is inf"):
        plant.command([0.1, np.inf, 0.0])
    with pytest.raises(PlantError, match="expected 3 numbers, got 2"):
        plant.command([0.1, 0.0])
    with pytest.raises(PlantError, match="dt_s"):
        plant.step(float("nan"))
    assert isinstance(PlantError("x"), ValueError)


def test_true_wind_is_the_field_at_the_vehicle(params_q):
    wind = wind_field("uniform:-0.5,0.25,0")
    plant = Plant(params_q, _start(), wind=wind)
    np.testing.assert_allclose(plant.true_wind_ned_mps(), [-0.5, 0.25, 0.0])
