"""The identification fit on synthetic flights: flights simulated with known parameters, the fit
started from the nominal vehicle, the known parameters recovered (issue 15)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from sim_device.plant import Plant
from sim_device.world import start_state
from station.common.errors import UserError
from station.common.flight_csv import Flight
from station.experiments import identification as ident
from station.experiments.log_flights import LoggedFlight, fit_actuators
from station.experiments.validation import simulate
from station.params.vehicle import ActuatorLags, load_vehicle

NOMINAL = load_vehicle("rgblimp")
TRUE_VALUES = {"yaw_offset": 0.0040, "drag": 0.2800, "pitch_moment": 0.0620}


def _synthetic_flight(params, name: str, inputs: tuple[float, float, float], seconds: float):
    """A flight of the dataset's form: released level at 0.8 m/s, constant inputs, 60 Hz."""
    n = round(seconds * 60)
    x0 = np.zeros(12)
    x0[2], x0[4], x0[6] = -1.5, np.deg2rad(8.0), 0.8
    seed = Flight(name, np.tile(x0, (n, 1)), np.tile(np.array(inputs), (n, 1)))
    return Flight(name, simulate(params, seed), seed.inputs)


@pytest.fixture(scope="module")
def synthetic():
    truth = ident.with_values(NOMINAL, TRUE_VALUES)
    inputs = [
        (0.0201, 0.0201, 0.0747),  # straight, as the dataset's
        (0.0201, 0.0201, 0.1047),
        (0.0167, 0.0529, 0.0847),  # a spiral
    ]
    return [_synthetic_flight(truth, f"synthetic_{i}", u, 6.0) for i, u in enumerate(inputs)]


@pytest.fixture(scope="module")
def fitted(synthetic):
    return ident.fit(NOMINAL, synthetic, tuple(TRUE_VALUES), max_evaluations=15)


def test_the_fit_recovers_known_parameters_from_synthetic_flights(fitted):
    result = fitted
    for name, true in TRUE_VALUES.items():
        nominal = ident.parameter_value(NOMINAL, ident.PARAMETERS[name])
        error = abs(result.values[name] - true)
        # The weak prior pulls towards the nominal value: allow 10 % of the distance to it.
        assert error < 0.1 * abs(true - nominal), (name, result.values[name], true)
    assert result.cost < 0.05 * result.cost_nominal


def test_the_identified_vehicle_flies_the_synthetic_flights_like_the_truth(synthetic, fitted):
    identified = ident.with_values(NOMINAL, fitted.values)
    for flight in synthetic:
        row = ident.judge_flight(NOMINAL, identified, flight)
        assert abs(row["identified"]["errors"]["turn_rate_dps"]) < 0.3
        assert abs(row["identified"]["errors"]["turn_rate_dps"]) < abs(
            row["nominal"]["errors"]["turn_rate_dps"]
        )


def test_a_parameter_only_moves_within_its_bounds():
    p = ident.PARAMETERS["yaw_damping"]
    assert p.upper < 0  # a damping: the fit may never make it push
    changed = ident.with_values(NOMINAL, {"yaw_damping": -0.02, "drag": 0.3})
    assert changed.aero.rate_damping_nms == (-0.0503, -0.0264, -0.02)
    assert changed.aero.drag[0] == 0.3 and changed.aero.drag[1:] == NOMINAL.aero.drag[1:]


def _named(name: str, inputs) -> Flight:
    return Flight(name, np.zeros((30, 12)), np.tile(np.array(inputs, dtype=float), (30, 1)))


def test_the_split_alternates_within_each_group_of_identical_inputs():
    flights = [_named(f"g1_{i}", (1, 1, 0.07)) for i in range(4)]
    flights += [_named(f"g2_{i}", (1, 1, 0.09)) for i in range(4)]
    flights += [_named(f"s_{i}", (1, 2 + i, 0.08)) for i in range(4)]
    train, held = ident.split_flights(flights, "alternate")
    assert [f.file for f in held] == ["g1_1", "g1_3", "g2_1", "g2_3", "s_1", "s_3"]
    assert len(train) == 6 and not {f.file for f in train} & {f.file for f in held}
    assert ident.split_flights(flights, "none") == (flights, [])
    with pytest.raises(UserError, match="split"):
        ident.split_flights(flights, "random")


def test_actuator_time_constants_are_recovered_from_commands_and_applied_values():
    params = load_vehicle("rgblimp-q")
    truth = dataclasses.replace(params, actuators=ActuatorLags(0.25, 0.15, 0.06))
    rng = np.random.default_rng(3)
    lower, upper = (np.array(b) for b in params.input_bounds_si())
    plant = Plant(truth, start_state(1.5), u0=np.zeros(3), held=True)  # the plant's own lags
    dt, t, commands, applied = 0.025, [], [], []
    command = plant.commanded_inputs
    for k in range(240):
        if k % 12 == 0:  # a new command every 0.3 s; big mass steps reach the rate limit
            command = rng.uniform(lower, upper)
        t.append(k * dt)
        applied.append(plant.applied_inputs)
        commands.append(command)
        plant.command(command)
        plant.step(dt)
    times = np.array(t)
    log = LoggedFlight(
        path=Path("synthetic.mcap"),
        release_s=0.0,
        commands_t_s=times,
        commands_si=np.array(commands),
        applied_t_s=times,
        applied_si=np.array(applied),
        grid_t_s=times,
        states=np.zeros((len(times), 12)),
    )
    result = fit_actuators(params, [log])
    assert result["identified"] and not result["not_excited"]
    for key, true in zip(
        ("thrust_time_constant_s", "mass_time_constant_s", "mass_rate_limit_mps"),
        (0.25, 0.15, 0.06),
        strict=True,
    ):
        assert result["values"][key] == pytest.approx(true, rel=0.05), key
    assert result["rms"] < 0.1 * result["rms_nominal"]


def test_a_log_without_applied_values_leaves_the_actuators_alone():
    params = load_vehicle("rgblimp-q")
    log = LoggedFlight(
        Path("real.mcap"), 0.0, np.zeros(2), np.zeros((2, 3)),
        None, None, np.zeros(2), np.zeros((2, 12)),
    )  # fmt: skip
    result = fit_actuators(params, [log])
    assert not result["identified"] and "applied values" in result["reason"]
