"""The performance bound (station/problems/flight_bound.py): a real optimum of the plant's flight.

Small grids keep these quick; `rgblimp bound` uses finer ones. What is checked: the solutions meet
every constraint they claim, they fly as solved when replayed on the plant (so the optimiser's
dynamics, wind and actuators are the plant's), and holding the line until the wind is felt costs
offset, as it must.
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

from sim_device.actuators import IDEAL_ACTUATORS, ActuatorParams
from station.experiments.bound import replay, takeoff_state
from station.params.vehicle import GF_TO_N, load_vehicle
from station.problems.flight_bound import BoundSettings, onset_x_m, solve_bound
from station.simulation.winds import wind_field

PARAMS = load_vehicle("rgblimp-q")
FAN = wind_field("crosswind-1.0")
SETTINGS = BoundSettings(steps=50)  # under 3 × MIN_COARSE_STEPS: one start each


def _wind(p):
    return ca.vertcat(*FAN.mean_wind_expression(p, ca))


@pytest.fixture(scope="module")
def start():
    return takeoff_state(PARAMS, "crosswind-1.0", ActuatorParams.of(PARAMS))


@pytest.fixture(scope="module")
def onset():
    return onset_x_m(FAN.mean_wind_at, 1.5, 0.1)


@pytest.fixture(scope="module")
def bounds(start, onset):
    x0, a0 = start
    anticipating = solve_bound(PARAMS, _wind, x0, a0, SETTINGS, guesses_s=(6.5,))
    holding = dataclasses.replace(SETTINGS, onset_x_m=onset)
    non_anticipating = solve_bound(PARAMS, _wind, x0, a0, holding, guesses_s=(6.5,))
    return {"anticipating": anticipating, "non_anticipating": non_anticipating}


def test_the_wind_is_first_felt_before_the_jet_s_centre_line(onset):
    assert 1.5 < onset < 3.0  # the jet's axis is x = 3 m; it is 0.3-0.4 m wide at 2 m
    assert np.linalg.norm(FAN.mean_wind_at(np.array([onset, 0.0, -1.5]))) >= 0.1
    assert np.linalg.norm(FAN.mean_wind_at(np.array([onset - 0.02, 0.0, -1.5]))) < 0.1


@pytest.mark.parametrize("kind", ["anticipating", "non_anticipating"])
def test_the_bound_meets_every_constraint_it_claims(bounds, start, kind):
    result = bounds[kind]
    assert result.success, result.status
    np.testing.assert_allclose(result.x[0], start[0], atol=1e-9)
    assert result.x[-1, 0] == pytest.approx(SETTINGS.arena_end_x_m, abs=1e-6)
    assert result.max_abs_psi_deg <= SETTINGS.max_abs_psi_deg + 1e-6
    altitude = -result.x[:, 2]
    assert np.abs(altitude - SETTINGS.altitude_m).max() <= SETTINGS.altitude_band_m + 1e-6
    assert np.abs(result.applied[:, 1:]).max() <= PARAMS.arm.delta_limit_mm * 1e-3 + 1e-7
    lo, hi = PARAMS.arm.thrust_range_gf
    assert lo * GF_TO_N - 1e-7 <= result.thrust_command_n.min()
    assert result.thrust_command_n.max() <= hi * GF_TO_N + 1e-7
    mass_speed = np.abs(np.diff(result.applied[:, 1:], axis=0)) / np.diff(result.t_s)[:, None]
    assert mass_speed.max() <= SETTINGS.mass_rate_limit_mps * (1 + 1e-6)


@pytest.mark.parametrize("kind", ["anticipating", "non_anticipating"])
def test_replayed_on_the_plant_the_bound_flies_as_solved(bounds, start, kind):
    result = bounds[kind]
    flown = replay(PARAMS, FAN, result, start[0], IDEAL_ACTUATORS)
    assert np.abs(flown[:, :3] - result.x[:, :3]).max() < 0.03
    assert np.degrees(np.abs(flown[:, 5] - result.x[:, 5]).max()) < 1.0


def test_holding_the_line_until_the_wind_is_felt_costs_offset(bounds, onset):
    anticipating, holding = bounds["anticipating"], bounds["non_anticipating"]
    before = holding.x[:, 0] < onset
    assert before.sum() > 5
    assert np.abs(holding.x[before, 1]).max() <= SETTINGS.hold_y_m + 1e-6
    assert np.degrees(np.abs(holding.x[before, 5]).max()) <= SETTINGS.hold_psi_deg + 1e-6
    # The anticipating optimum moves upwind before the jet; holding the line cannot.
    assert anticipating.x[anticipating.x[:, 0] < onset, 1].min() < -0.05
    assert abs(anticipating.final_y_m) + 0.05 < abs(holding.final_y_m)


def test_through_the_plants_lagged_actuators_the_bounds_inputs_do_no_better(bounds, start):
    # The bound relaxes the actuators (the mass may move at its full rate at once); the real
    # lagged ones can only lose some of that, so the bound stays optimistic.
    result = bounds["non_anticipating"]
    flown = replay(PARAMS, FAN, result, start[0], ActuatorParams.of(PARAMS))
    assert abs(flown[-1, 1]) >= abs(result.final_y_m) - 0.01


def test_bound_cli_json_shape_and_errors(tmp_path):
    # 50 intervals as SETTINGS: IPOPT converges there in 10 s of CPU here, at 30 in 25 s.
    run = subprocess.run(
        [sys.executable, "-m", "station.cli", "bound", "--steps", str(SETTINGS.steps)]
        + ["--controllers", "pid"]
        + ["--json"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout)
    assert {"vehicle", "wind", "constraints", "onset_x_m", "target_abs_y_m", "bounds"} <= set(
        report
    )
    assert list(report["bounds"]) == ["anticipating", "non_anticipating"]
    for entry in report["bounds"].values():
        assert {"success", "final_y_m", "max_abs_psi_deg", "meets_target", "replay"} <= set(entry)
        assert math.isfinite(entry["final_y_m"]) and isinstance(entry["meets_target"], bool)
    (pid,) = report["controllers"]
    assert pid["controller"] == "pid" and pid["exit_reason"] == "arena-end"
    assert pid["meets_target"] is False  # PID: final y 0.60 m, |ψ| up to 18° in this jet
    for bad, message in (
        (["--wind", "gale"], "unknown wind scenario"),
        (["--controllers", "lqr-x"], "unknown 'lqr-x'"),
        (["--psi-max-deg", "0"], "--psi-max-deg must be > 0"),
        (["--vehicle", "rgblimp"], "needs the moving-mass arm"),
    ):
        bad_run = subprocess.run(
            [sys.executable, "-m", "station.cli", "bound", *bad],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert bad_run.returncode == 2 and message in bad_run.stderr, bad_run.stderr
        assert "Traceback" not in bad_run.stderr
