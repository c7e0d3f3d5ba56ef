"""The map gate (station/control/map_gate.py): a wrong map is down-weighted, a right one kept.

Constructed inputs: a vehicle flying along x at 1 m/s through a side-wind jet the map knows
(v_y = 1 m/s at its centre, 0.3 m wide); the MHE's wind is the wind the vehicle met `lag_s`
before (the lag the gate allows for), scaled by how much of the mapped jet is really there.
"""

from __future__ import annotations

import numpy as np
import pytest

from firmware_protocol.state import EAST, SURGE
from station.common.lifecycle import StateEstimate
from station.control.map_gate import MapGate
from station.control.mpc import Mpc
from station.params.vehicle import load_vehicle
from station.problems import ocp
from station.problems.ocp import MapGateSettings
from tests.unit.test_mpc_track import Recording

DT = 0.025
JET_X_M = 3.0


def jet(x_m):
    return np.exp(-(((np.asarray(x_m, dtype=float) - JET_X_M) / 0.3) ** 2))


class Jet:
    """The map: a side-wind jet across the arena at x = 3 m, confidence 1."""

    def wind_at(self, p_ned_m):
        p = np.atleast_2d(p_ned_m)
        return np.column_stack([np.zeros(len(p)), jet(p[:, 0]), np.zeros(len(p))])

    def confidence_at(self, p_ned_m):
        return np.ones(len(np.atleast_2d(p_ned_m)))


def fly_gate(real_fraction, settings=None, until_x_m=3.5, noise_mps=0.0, seed=0):
    """The gate's gain along a flight at 1 m/s from x = 0, the real jet `real_fraction` of the
    mapped one; returns (x (n,), gain (n,))."""
    gate = MapGate(settings or MapGateSettings())
    lag = gate.settings.lag_s
    rng = np.random.default_rng(seed)
    xs, gains = [], []
    for k in range(round(until_x_m / DT) + 1):
        t = k * DT
        p = np.array([t * 1.0, 0.0, -1.5])
        met = gate.lagged_position(t, p)
        mhe = np.array([0.0, real_fraction * float(jet(max(t - lag, 0.0))), 0.0])
        mhe += rng.normal(0.0, noise_mps, 3)
        gains.append(gate.update(t, Jet().wind_at(met)[0], mhe, 1.0))
        xs.append(p[0])
    return np.array(xs), np.array(gains)


def test_a_right_map_is_trusted_once_its_wind_is_met():
    x, gain = fly_gate(1.0)
    assert np.all(gain[x < 2.0] == 0.0)  # no evidence yet: the prior, 0
    assert gain[-1] > 0.9


def test_a_map_of_a_fan_that_is_off_is_not_used():
    x, gain = fly_gate(0.0)
    assert np.all(gain == 0.0)
    # Trusted until disproved instead, the gate closes as soon as the jet is missed.
    x, gain = fly_gate(0.0, MapGateSettings(prior=1.0))
    assert gain[x < 2.0].min() == pytest.approx(1.0)
    assert gain[-1] < 0.05


def test_a_fan_at_half_the_mapped_speed_gets_about_half():
    _, gain = fly_gate(0.5)
    assert gain[-1] == pytest.approx((0.5 - 0.1) / 0.9, abs=0.05)  # less the dead zone


def test_the_mhe_noise_alone_does_not_open_the_gate():
    # Calm, an MHE as noisy as in the jet's turbulence (0.2 m/s): the dead zone holds it at 0.
    _, gain = fly_gate(0.0, noise_mps=0.02)
    assert gain.max() == 0.0
    _, right = fly_gate(1.0, noise_mps=0.2)
    assert right[-1] > 0.6


def test_where_the_map_predicts_no_change_there_is_no_evidence():
    _, gain = fly_gate(1.0, until_x_m=1.5)  # before the jet: the map and the MHE agree on 0
    assert np.all(gain == 0.0)
    _, gain = fly_gate(0.0, MapGateSettings(prior=0.7), until_x_m=1.5)
    assert np.all(gain == pytest.approx((0.7 - 0.1) / 0.9))


def test_the_evidence_fades():
    gate = MapGate(MapGateSettings(memory_s=0.5))
    x, gain = fly_gate(1.0, gate.settings, until_x_m=7.0)
    assert gain[np.searchsorted(x, 3.5)] > 0.8
    assert gain[-1] == 0.0  # 3 s past the jet the evidence has gone


def test_window_zero_is_no_gate():
    _, gain = fly_gate(0.0, MapGateSettings(window_s=0.0))
    assert np.all(gain == 1.0)


def _mpc_winds(real_fraction):
    """The MPC's stage winds at each tick of a flight along x at 1 m/s, with the jet map."""
    params = load_vehicle("rgblimp-q")
    st = ocp.track_mpc_settings()
    m = st.horizon

    def plan(x0):
        return np.array([x0 + np.r_[k * st.dt_s, np.zeros(11)] for k in range(m + 1)])

    mpc = Mpc(params, st, Jet())
    mpc.backend = Recording(m, plan)
    lag = st.map_gate.lag_s
    for k in range(round(3.5 / DT) + 1):
        t = k * DT
        x = np.zeros(12)
        x[0], x[2], x[SURGE], x[EAST] = t, -1.5, 1.0, 0.0
        mhe = np.array([0.0, real_fraction * float(jet(max(t - lag, 0.0))), 0.0])
        mpc.step(StateEstimate(x, mhe), t)
    return mpc, mhe


def test_the_mpc_flies_a_wrong_map_as_the_constant_wind_mpc_and_a_right_one_with_it():
    wrong, mhe = _mpc_winds(0.0)
    for winds in wrong.backend.winds:
        np.testing.assert_array_equal(winds, np.broadcast_to(mhe, winds.shape))
    right, mhe = _mpc_winds(1.0)
    gain = right.gate.gain
    assert gain > 0.9
    # Stage k, k samples ahead of x = 3.5 (at 1 m/s): v̂ plus the gain times the change the map
    # predicts from here (the jet falling behind the vehicle), not v̂ held.
    st = ocp.track_mpc_settings()
    x_stage = 3.5 + st.dt_s * np.arange(st.horizon)
    expected = mhe[1] + gain * (jet(x_stage) - jet(3.5))
    np.testing.assert_allclose(right.backend.winds[-1][:, 1], expected, atol=1e-9)
