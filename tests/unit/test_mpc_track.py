"""The MPC that predicts with a wind field, and the track-holding objective (fast back end).

The wind fields are simple ones made here (uniform, empty, one that changes along x); the
closed loop is the controller's own model as the plant (tests/unit/model_loop.py).
"""

from __future__ import annotations

import numpy as np
import pytest

from firmware_protocol.state import EAST, SURGE, YAW
from station.common.lifecycle import StateEstimate
from station.control.mpc import Mpc
from station.estimation.mhe import Mhe
from station.params.vehicle import load_vehicle
from station.problems import ocp
from station.problems.backends.fast import FastMpc
from station.problems.ocp import MheSettings
from tests.unit.model_loop import ModelFlight, fly

M = ocp.track_mpc_settings().horizon


@pytest.fixture(scope="module")
def params():
    return load_vehicle("rgblimp-q")


class Uniform:
    """The same wind everywhere, with a given confidence (0: an empty map)."""

    def __init__(self, wind, confidence=1.0):
        self.wind, self.confidence = np.asarray(wind, float), confidence

    def wind_at(self, p_ned_m):
        return np.tile(self.wind, (len(np.atleast_2d(p_ned_m)), 1))

    def confidence_at(self, p_ned_m):
        return np.full(len(np.atleast_2d(p_ned_m)), self.confidence)


class AlongX:
    """A side wind that grows along the arena: v_y = gain·x."""

    def __init__(self, gain):
        self.gain = gain

    def wind_at(self, p_ned_m):
        p = np.atleast_2d(p_ned_m)
        return np.column_stack([np.zeros(len(p)), self.gain * p[:, 0], np.zeros(len(p))])

    def confidence_at(self, p_ned_m):
        return np.ones(len(np.atleast_2d(p_ned_m)))


class Recording:
    """A back end that records the wind it is given and plans the previous command; `x_plan`:
    the plan's states, or a function of x0 giving them."""

    def __init__(self, horizon, x_plan):
        self.winds, self.horizon, self.x_plan = [], horizon, x_plan

    def reset(self):
        pass

    def solve(self, x0, wind, u_prev, iterations=None):
        from station.problems.backends.types import MpcSolution

        self.winds.append(np.array(wind))
        x_plan = self.x_plan(x0) if callable(self.x_plan) else self.x_plan
        return MpcSolution(np.tile(u_prev, (self.horizon, 1)), x_plan, 1, True, "ok")


def _state(x_m=1.0, y_m=0.0, speed=1.0):
    x = np.zeros(12)
    x[0], x[EAST], x[2], x[SURGE] = x_m, y_m, -1.5, speed
    return x


UNGATED = ocp.MapGateSettings(window_s=0.0)
"""The map trusted whatever the MHE sees (the gate: tests/unit/test_map_gate.py)."""


def test_each_stage_gets_the_map_at_its_predicted_place_plus_the_residual(params):
    st = ocp.track_mpc_settings(map_gate=UNGATED)
    # The previous plan flies along x at 1 m/s from x = 1; this tick is one sample later.
    plan = np.array([_state(1.0 + k * st.dt_s) for k in range(M + 1)])
    mpc = Mpc(params, st, AlongX(0.2))
    mpc.backend = Recording(M, plan)
    mhe_wind = np.array([0.0, 0.5, 0.0])  # the map says 0.2 here: residual 0.3
    mpc.step(StateEstimate(_state(1.0), mhe_wind), 0.0)
    mpc.step(StateEstimate(_state(1.0 + st.dt_s), mhe_wind), st.dt_s)
    winds = mpc.backend.winds[-1]
    assert winds.shape == (M, 3)
    x_stage = 1.0 + st.dt_s * np.arange(1, M + 1)  # stage k starts k samples from now
    residual = 0.5 - 0.2 * (1.0 + st.dt_s)
    np.testing.assert_allclose(winds[:, 1], 0.2 * x_stage + residual, atol=1e-12)
    # Without a map the MPC gets the MHE's wind itself, held.
    plain = Mpc(params, st)
    plain.backend = Recording(M, plan)
    plain.step(StateEstimate(_state(1.0), mhe_wind), 0.0)
    np.testing.assert_array_equal(plain.backend.winds[-1], mhe_wind)


def test_the_residual_fades_where_the_map_is_confident(params):
    st = ocp.track_mpc_settings(map_residual_decay_s=0.1, map_gate=UNGATED)
    plan = np.array([_state(1.0 + k * st.dt_s) for k in range(M + 1)])
    for confidence, far_residual in ((1.0, 0.0), (0.0, 0.3)):
        mpc = Mpc(params, st, Uniform([0.0, 0.2, 0.0], confidence))
        mpc.backend = Recording(M, plan)
        mpc.step(StateEstimate(_state(), np.array([0.0, 0.5, 0.0])), 0.0)
        winds = mpc.backend.winds[-1]
        assert winds[0, 1] == pytest.approx(0.5)  # now: the MHE's wind
        assert winds[-1, 1] - 0.2 == pytest.approx(far_residual, abs=1e-3)


def test_until_the_estimators_wind_is_ready_the_map_alone_is_flown(params):
    # A controlled take-off: at the release the MHE's wind is its prior (zero), which as a
    # residual would cancel the map; while `wind_ready` is False the map is flown alone, gated
    # or not (the MHE can neither confirm nor contradict it yet).
    st = ocp.track_mpc_settings()
    mpc = Mpc(params, st, Uniform([0.0, 0.7, 0.0]))
    mpc.backend = Recording(M, np.array([_state() for _ in range(M + 1)]))
    mpc.step(StateEstimate(_state(), np.zeros(3), wind_ready=False), 0.0)
    np.testing.assert_allclose(mpc.backend.winds[-1][:, 1], 0.7)
    mpc.step(StateEstimate(_state(), np.zeros(3)), st.dt_s)  # ready: unconfirmed, the MHE's
    np.testing.assert_allclose(mpc.backend.winds[-1][..., 1], 0.0, atol=1e-12)
    # Without a map the MHE's wind is flown either way (there is nothing better).
    plain = Mpc(params, st)
    plain.backend = Recording(M, np.array([_state() for _ in range(M + 1)]))
    plain.step(StateEstimate(_state(), np.array([0.0, 0.2, 0.0]), wind_ready=False), 0.0)
    np.testing.assert_array_equal(plain.backend.winds[-1], [0.0, 0.2, 0.0])


def test_per_stage_winds_reach_the_prediction(params):
    st = ocp.track_mpc_settings()
    backend = FastMpc(params, st)
    x0, u_prev = _state(), Mpc(params, st).default_command()
    winds = np.zeros((M, 3))
    winds[M // 2 :, 1] = 0.8  # a side wind in the second half of the horizon only
    sol = backend.solve(x0, winds, u_prev, iterations=10)
    # The plan's states are the model rolled out through each stage's own wind.
    step = ocp.discrete_step(params, st.dt_s, st.rk4_substeps, saturate=st.saturate_aero)
    x, rolled = x0, [x0]
    for k in range(M):
        x = np.asarray(step(x, sol.u[k], winds[k])).ravel()
        rolled.append(x)
    np.testing.assert_allclose(sol.x, np.array(rolled), atol=1e-6)
    held = np.array(rolled)
    x = x0
    for k in range(M):
        x = np.asarray(step(x, sol.u[k], winds[0])).ravel()
    assert np.abs(x[EAST] - held[-1, EAST]) > 1e-3  # the late wind moved the prediction


def test_a_uniform_or_empty_map_flies_as_the_constant_wind_mpc(params):
    st = ocp.track_mpc_settings(map_gate=UNGATED)
    wind = np.array([0.1, 0.4, 0.0])
    controllers = [
        Mpc(params, st),
        Mpc(params, st, Uniform(wind)),
        Mpc(params, st, Uniform(0 * wind, 0.0)),
    ]
    for c in controllers:
        c.setup()
    x = _state(0.5, 0.2)
    for k in range(6):
        outs = [c.step(StateEstimate(x, wind), k * 0.025) for c in controllers]
        for out in outs[1:]:
            np.testing.assert_allclose(out.u, outs[0].u, rtol=0, atol=1e-12)
        x = outs[0].predicted_x[1]


def test_crab_heading_cancels_the_side_wind_within_the_limit():
    st = ocp.track_mpc_settings(max_crab_deg=20.0)
    winds = np.array([[0.0, 0.2, 0.0], [0.0, -0.2, 0.0], [0.0, 2.0, 0.0], [0.4, 0.3, 0.0]])
    psi, ground = ocp.track_velocity(st, winds)
    np.testing.assert_allclose(psi[:2], [-np.arctan2(0.2, 1.0), np.arctan2(0.2, 1.0)])
    assert psi[2] == pytest.approx(-np.radians(20.0))  # 63° wanted: the limit
    # A tailwind raises the ground speed so the air speed stays 1 m/s.
    assert ground[3] == pytest.approx(1.4) and psi[3] == pytest.approx(-np.arctan2(0.3, 1.0))
    # Up to the vehicle's forward-speed bound: past it the air speed gives way instead.
    strong = np.array([[0.68, -0.18, 0.0]])
    psi, ground = ocp.track_velocity(st, strong)
    assert st.track_max_ground_speed_mps == 1.5 and ground[0] == pytest.approx(1.5)
    assert psi[0] == pytest.approx(np.arctan2(0.18, 1.5 - 0.68))
    for vehicle in ("rgblimp-q", "rgblimp", "rgblimp-identified"):
        assert load_vehicle(vehicle).limits.forward_speed_range_mps[1] == 1.5
    # Line of sight: an offset asks for more heading, but never past the limit.
    coef, target = ocp.line_of_sight_terms(st, np.zeros(3), np.array([0.2, 1.5, -1.5]))
    np.testing.assert_allclose(coef, [1 / st.track_lookahead_m, 0.0, 0.0])
    np.testing.assert_allclose(target, [0.0, -np.radians(20.0), np.radians(20.0)])
    # The paper's objective regulates ψ to 0 whatever the wind.
    assert not np.any(ocp.crab_heading_rad(ocp.MpcSettings(), winds))


def _side_wind_flight(params, settings, wind_y=0.3, duration_s=12.0):
    mhe, mpc = Mhe(params, MheSettings()), Mpc(params, settings)
    mhe.setup()
    mpc.setup()
    flight = ModelFlight(duration_s=duration_s, wind_ned_mps=(0.0, wind_y, 0.0), wind_start_s=0.5)
    return fly(params, mhe, mpc, flight)


def test_track_mode_crabs_into_a_steady_side_wind_and_holds_the_line(params):
    rec = _side_wind_flight(params, ocp.track_mpc_settings(max_crab_deg=25.0))
    late = rec.t_s >= 9.0
    crab = -np.arctan2(0.3, 1.0)
    assert np.abs(rec.x_true[late, YAW] - crab).max() < np.radians(4.0)
    assert np.abs(rec.x_true[late, EAST]).max() < 0.15
    # No hard bound on ψ (a soft one cost ten times the solve time): a few degrees over.
    assert np.degrees(np.abs(rec.x_true[:, YAW])).max() < 25.0 + 4.0
    assert abs(rec.x_true[-1, 2] + 1.5) < 0.1  # the altitude held
    heading = _side_wind_flight(params, ocp.paper_mpc_settings())
    assert abs(heading.x_true[-1, EAST]) > 2 * abs(rec.x_true[-1, EAST])


def test_the_crab_limit_holds_in_a_wind_that_needs_more(params):
    rec = _side_wind_flight(params, ocp.track_mpc_settings(max_crab_deg=10.0), duration_s=6.0)
    assert np.degrees(np.abs(rec.x_true[:, YAW])).max() < 10.0 + 4.0
    # So it drifts, as it must: twice as far as the 0.15 m the 25° limit holds (above). The
    # weight on the offset itself pushes the heading to the limit's few degrees over.
    assert rec.x_true[-1, EAST] > 0.3
