"""The controller's CasADi model and the numpy plant are one page of physics (DESIGN.md, example 3).

With the plant's extra effects off (ideal actuators, the wind passed in) and the controller's
saturation and regularisation off, their derivatives must agree to 1e-9 relative.
"""

from __future__ import annotations

import numpy as np
import pytest

from sim_device.dynamics import derivatives
from station.model.dynamics import NX, VehicleModel
from station.params.vehicle import load_vehicle


def _random_case(rng, params):
    x = np.concatenate(
        [
            rng.uniform(-5, 5, 3),
            rng.uniform(-0.6, 0.6, 3) * [1, 1, 5],  # φ, θ within ±0.6 rad, ψ anywhere
            rng.uniform([0.2, -0.3, -0.3], [1.5, 0.3, 0.3]),
            rng.uniform(-0.5, 0.5, 3),
        ]
    )
    lo, hi = params.input_bounds_si()
    u = rng.uniform(lo, hi)
    wind = rng.uniform(-1.0, 1.0, 3) * [1, 1, 0.3]
    return x, u, wind


@pytest.mark.parametrize("vehicle", ["rgblimp", "rgblimp-q"])
def test_model_and_plant_derivatives_agree(vehicle):
    params = load_vehicle(vehicle)
    model = VehicleModel(params, saturate=False, speed_eps_mps=0.0)
    rng = np.random.default_rng(20261213)
    worst = 0.0
    for _ in range(200):
        x, u, wind = _random_case(rng, params)
        expected = derivatives(params, x, u, wind)
        got = np.array(model.f(x, u, wind)).ravel()
        assert got.shape == (NX,)
        scale = np.maximum(np.abs(expected), 1e-3 * np.max(np.abs(expected)))
        worst = max(worst, float(np.max(np.abs(got - expected) / scale)))
    assert worst < 1e-9, f"largest relative difference {worst:.3e}"


def test_the_check_notices_a_changed_parameter():
    params = load_vehicle("rgblimp-q")
    model = VehicleModel(params, saturate=False, speed_eps_mps=0.0)
    other = load_vehicle("rgblimp")  # different drag, masses and actuation
    x, u, wind = _random_case(np.random.default_rng(1), params)
    u = np.array([u[0], u[0], 0.0747])  # a valid input for the original vehicle
    assert not np.allclose(derivatives(other, x, u, wind), np.array(model.f(x, u, wind)).ravel())
