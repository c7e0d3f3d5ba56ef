"""The station's actuator model and the plant's actuators: one law, two implementations."""

from __future__ import annotations

import numpy as np

from sim_device.plant import Plant
from sim_device.world import start_state
from station.estimation.actuators import ActuatorModel
from station.params.vehicle import arm_command_si, load_vehicle

PARAMS = load_vehicle("rgblimp-q")
DT = 0.025


def test_the_model_follows_the_plants_actuators_through_steps_and_rate_limits():
    rng = np.random.default_rng(7)
    lower, upper = (np.array(b) for b in PARAMS.input_bounds_si())
    plant = Plant(PARAMS, start_state(1.5), u0=np.zeros(3), held=True)
    model = ActuatorModel(PARAMS)
    model.step(plant.commanded_inputs, 0.0)
    worst = np.zeros(3)
    command = np.zeros(3)
    for k in range(200):
        if k % 6 == 0:  # a new command every 150 ms: big jumps hit the mass's rate limit
            command = rng.uniform(lower, upper)
        plant.command(command)
        start = plant.applied_inputs
        plant.step(DT)
        mean = model.step(plant.commanded_inputs, DT)
        worst = np.maximum(worst, np.abs(model.state - plant.applied_inputs))
        # The mean over the interval lies between the states at its two ends.
        lo, hi = np.minimum(start, plant.applied_inputs), np.maximum(start, plant.applied_inputs)
        assert np.all(mean >= lo - 1e-6) and np.all(mean <= hi + 1e-6)
    # RK4 in 10 ms substeps (the rate limit's kink costs it most) against the exact solution:
    # within a milligram-force and 10 µm.
    assert worst[0] < 1e-5 and worst[1] < 1e-5 and worst[2] < 1e-5


def test_a_large_mass_step_ramps_at_the_rate_limit():
    model = ActuatorModel(PARAMS)
    model.step(np.zeros(3), 0.0)
    target = arm_command_si(10.0, 45.0, -45.0)
    model.step(target, 0.1)
    rate = PARAMS.actuators.mass_rate_limit_mps
    assert np.allclose(model.state[1:], [rate * 0.1, -rate * 0.1])
