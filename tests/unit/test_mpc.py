"""MPC (fast back end) in a closed loop with the MHE on the controller's own model; failures.

Truth: the RK4 model with 4 substeps, pose noise 0.8 mm / 0.1° RMS. Each flight is a few hundred
ticks of about a millisecond each.
"""

from __future__ import annotations

import numpy as np
import pytest

from station.common.lifecycle import StateEstimate
from station.control.mpc import Mpc
from station.estimation.mhe import Mhe
from station.params.vehicle import GF_TO_N, load_vehicle
from station.problems import ocp
from station.problems.ocp import MheSettings, MpcSettings
from tests.unit.model_loop import ModelFlight, fly


@pytest.fixture(scope="module")
def params():
    return load_vehicle("rgblimp-q")


def _flight(params, mpc_settings: MpcSettings, x0: np.ndarray, duration_s: float = 8.0):
    mhe = Mhe(params, MheSettings())
    mpc = Mpc(params, mpc_settings)
    mhe.setup()
    mpc.setup()
    flight = ModelFlight(duration_s=duration_s, wind_ned_mps=(0.0, 0.0, 0.0))
    return fly(params, mhe, mpc, flight, x0=x0)


def _offset_start() -> np.ndarray:
    x0 = np.zeros(12)
    x0[1], x0[2], x0[5], x0[6] = 0.5, -1.5, np.deg2rad(10.0), 1.0
    return x0


def test_brings_heading_back_and_stops_the_lateral_drift(params):
    # Start 0.5 m off the line, heading 10° away from it. The paper's form (Qx on the last
    # state; the default): the LQR cost-to-go turns harder towards the line (next test).
    rec = _flight(params, ocp.paper_mpc_settings(), _offset_start(), duration_s=8.0)
    late = rec.t_s >= 2.0
    assert np.rad2deg(np.abs(rec.x_true[late, 5])).max() < 5.0
    y = rec.x_true[:, 1]
    # Open loop the heading error alone would carry it 1.7 m off in 8 s; the paper's cost
    # (ψ weighted 10× y, 0.5 s horizon) turns it back, then closes y slowly.
    assert y.max() < 0.75
    assert abs(y[-1]) < y.max() - 0.1
    assert all(rec.mpc_ok) and all(rec.mhe_ok)
    lo, hi = params.input_bounds_si()
    assert np.all(rec.u >= np.array(lo) - 1e-12) and np.all(rec.u <= np.array(hi) + 1e-12)


def test_lqr_terminal_cost_closes_the_offset_and_holds_altitude(params):
    # Same start: with the cost-to-go past the 0.5 s horizon the paper's weights trade heading
    # for y as an infinite horizon would (ψ up to ≈ 0.3 rad per metre of offset), so y closes
    # well within 8 s where the paper's form has only turned back; altitude comes back.
    x0 = _offset_start()
    lqr = _flight(params, ocp.lqr_mpc_settings(), x0, duration_s=8.0)
    paper = _flight(params, ocp.paper_mpc_settings(), x0, duration_s=8.0)
    assert abs(lqr.x_true[-1, 1]) < 0.1 < abs(paper.x_true[-1, 1])
    altitude_error_m = np.abs(lqr.x_true[:, 2] + 1.5)
    assert altitude_error_m.max() < 0.2 and altitude_error_m[-1] < 0.03
    assert all(lqr.mpc_ok) and all(lqr.mhe_ok)


def test_thrust_keeping_modes(params):
    x0 = _offset_start()
    # The cost as the paper writes it (Qx on the last state), with each thrust-keeping choice.
    paper = _flight(params, ocp.paper_mpc_settings(thrust_mode="paper"), x0, duration_s=5.0)
    speed = _flight(params, ocp.paper_mpc_settings(thrust_mode="speed"), x0, duration_s=5.0)
    thrust_gf_paper = paper.u[:, 0].mean() / GF_TO_N
    thrust_gf_speed = speed.u[:, 0].mean() / GF_TO_N
    # The cost as written rewards no thrust: F sinks and the blimp slows down.
    assert thrust_gf_paper < 6.0 and paper.x_true[-40:, 6].mean() < 0.7
    # A forward-speed reference keeps it flying near 1 m/s.
    assert thrust_gf_speed > 8.0 and abs(speed.x_true[-40:, 6].mean() - 1.0) < 0.1


def test_input_rate_weights_in_gf_mm_freeze_the_controller(params):
    x0 = _offset_start()
    # The paper's cost as written: its Qu read in gf/mm or in SI.
    si = _flight(params, ocp.paper_mpc_settings(weight_units="si"), x0, duration_s=2.0)
    gfmm = _flight(params, ocp.paper_mpc_settings(weight_units="gf-mm"), x0, duration_s=2.0)
    assert np.abs(gfmm.u[:, 1:]).max() < 2e-3
    assert np.abs(si.u[:, 1:]).max() > 20e-3


@pytest.fixture
def mpc(params):
    controller = Mpc(params, MpcSettings())
    controller.setup()
    return controller


def _estimate(x: np.ndarray, wind=(0.0, 0.0, 0.0)) -> StateEstimate:
    return StateEstimate(np.asarray(x, float), np.asarray(wind, float))


def test_non_finite_estimate_gives_the_shifted_plan(params, mpc):
    x = ocp.initial_state_from_pose(np.array([0, 0.3, -1.5, 0, 0, 0.1]))
    x[6] = 1.0
    good = mpc.step(_estimate(x), 0.0)
    assert good.stats.success and good.predicted_x is not None
    planned_next = mpc._plan[1].copy()
    bad = mpc.step(_estimate(np.full(12, np.nan)), 0.025)
    assert not bad.stats.success and "non-finite" in bad.stats.status
    np.testing.assert_allclose(bad.u, planned_next)
    nan_wind = mpc.step(_estimate(x, wind=(np.nan, 0, 0)), 0.05)
    assert not nan_wind.stats.success and np.all(np.isfinite(nan_wind.u))
    again = mpc.step(_estimate(x), 0.075)
    assert again.stats.success


def test_absurd_state_gives_a_finite_command_within_bounds(params, mpc):
    lo, hi = (np.array(b) for b in params.input_bounds_si())
    for x in (np.full(12, 1e6), np.r_[np.zeros(6), 50.0, -40.0, 30.0, 20.0, -20.0, 20.0]):
        out = mpc.step(_estimate(x), 0.0)
        assert np.all(np.isfinite(out.u))
        assert np.all(out.u >= lo) and np.all(out.u <= hi)


def test_a_plan_that_would_leave_a_state_bound_is_softened(params, mpc):
    # Pitching up at 2 rad/s from 80°: unconstrained, the plan would pass θ = 90°.
    x = np.zeros(12)
    x[2], x[4], x[6], x[10] = -1.5, 1.4, 1.0, 2.0
    out = mpc.step(_estimate(x), 0.0)
    assert out.stats.success and "softened" in out.stats.status
    assert out.predicted_x is not None
    assert out.predicted_x[:, 4].max() <= np.pi / 2 + 1e-3
