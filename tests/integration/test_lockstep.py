"""Lockstep flights: repeatable, the experiment's rules, and the baselines against the wind."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from station.control.open_loop import OpenLoopController
from station.control.pid import PidController
from station.estimation.pose_filter import PoseFilterEstimator
from station.params.vehicle import load_vehicle
from station.simulation.lockstep import MOCAP_LEAD_S, FlightSettings, run_flight

PARAMS = load_vehicle("rgblimp-q")


def _fly(controller_cls, **settings):
    estimator, controller = PoseFilterEstimator(), controller_cls(PARAMS)
    estimator.setup()
    controller.setup()
    return run_flight(PARAMS, estimator, controller, FlightSettings(**settings))


def test_same_seed_same_flight_other_seed_other_flight():
    a = _fly(PidController, wind="crosswind-1.0", time_limit_s=6.0, seed=4)
    b = _fly(PidController, wind="crosswind-1.0", time_limit_s=6.0, seed=4)
    c = _fly(PidController, wind="crosswind-1.0", time_limit_s=6.0, seed=5)
    np.testing.assert_array_equal(a.x_true, b.x_true)
    np.testing.assert_array_equal(a.u, b.u)
    assert a.metrics == b.metrics
    assert not np.array_equal(a.x_true, c.x_true)


def test_the_experiment_take_off_then_control_and_the_arena_end():
    result = _fly(PidController, wind="calm")
    assert result.exit_reason == "arena-end"
    assert result.x_true[-1, 0] >= 6.0
    np.testing.assert_allclose(result.x_true[0, :3], [0.0, 0.0, -1.5])
    takeoff = result.t_s < 1.0
    assert not result.controlled[takeoff].any() and result.controlled[~takeoff][:-1].all()
    np.testing.assert_allclose(result.u[takeoff], [[10 * 9.8e-3, 0.0, 0.0]] * takeoff.sum())
    # Mocap streams while the vehicle is in the releaser: the estimate is there from the release.
    assert np.isfinite(result.x_hat).all()
    error = result.x_hat[:, :3] - result.x_true[:, :3]
    assert np.abs(error).max() < 0.03  # mocap noise plus ≤ 25 ms of latency at ≤ 1 m/s
    assert result.metrics.rmse_y_m < 0.05
    assert abs(-result.x_true[-1, 2] - 1.5) < 0.15


def test_lateral_limit_and_time_limit_end_a_flight():
    drifting = _fly(OpenLoopController, wind="uniform:0,0.8,0", arena_length_m=math.inf)
    assert drifting.exit_reason == "lateral-limit"
    assert abs(drifting.x_true[-1, 1]) >= 2.0
    short = _fly(OpenLoopController, wind="calm", time_limit_s=2.0)
    assert short.exit_reason == "time-limit" and short.t_s[-1] == pytest.approx(2.0)


def test_in_a_crosswind_pid_beats_the_open_loop():
    open_loop = _fly(OpenLoopController, wind="crosswind-1.0")
    pid = _fly(PidController, wind="crosswind-1.0")
    assert abs(open_loop.metrics.final_y_m) > 1.0  # it drifts far
    assert pid.metrics.rmse_y_m < 0.8 * open_loop.metrics.rmse_y_m
    assert abs(pid.metrics.final_y_m) < 0.6 * abs(open_loop.metrics.final_y_m)
    assert pid.metrics.closed_loop_cost < open_loop.metrics.closed_loop_cost


def test_mocap_dropouts_do_not_break_the_loop():
    settings = FlightSettings(wind="calm", time_limit_s=4.0)
    lossy = dataclasses.replace(settings.mocap, dropout_probability=0.1, dropout_burst_frames=4.0)
    result = _fly(PidController, wind="calm", time_limit_s=4.0, mocap=lossy)
    assert result.mocap_frames_dropped > 20
    assert result.exit_reason == "time-limit"
    assert np.all(np.isfinite(result.u))
    assert result.metrics.rmse_y_m < 0.05


# -- MHE-MPC (fast back end) against the baselines --------------------------------------------


@pytest.fixture(scope="module")
def crosswind_flights():
    from station.flight.catalogue import make_pair

    flights = {}
    for name in ("open-loop", "pid", "mhe-mpc-fast"):
        estimator, controller = make_pair(name, PARAMS)
        estimator.setup()
        controller.setup()
        flights[name] = run_flight(
            PARAMS, estimator, controller, FlightSettings(wind="crosswind-1.0")
        )
    return flights


def test_mhe_mpc_beats_pid_and_open_loop_in_a_crosswind(crosswind_flights):
    mpc = crosswind_flights["mhe-mpc-fast"]
    assert mpc.exit_reason == "arena-end"
    assert not any(s is not None and not s.success for s in mpc.controller_stats)
    for name in ("open-loop", "pid"):
        other = crosswind_flights[name].metrics
        assert mpc.metrics.closed_loop_cost < 0.6 * other.closed_loop_cost, name
        assert mpc.metrics.crmse_y_m < 0.7 * other.crmse_y_m, name
        assert mpc.metrics.rmse_psi_deg < 0.6 * other.rmse_psi_deg, name
        assert mpc.metrics.rmse_y_m < other.rmse_y_m, name


@pytest.mark.xfail(
    strict=True,
    reason="issue 5 target not met by the fast MHE-MPC on the plant (measured 2026-12-13, "
    "seed 0): paper form max |ψ| 8.3°, final |y| 0.65 m, flying at 1.1 m below the jet's core; "
    "LQR preset (holds 1.5 m, in the core: peak wind 1.1 m/s) max |ψ| 28°, final |y| 0.40 m. "
    "No setting tried held |ψ| < 5° at 1.5 m in this jet. `rgblimp bound`: even an optimiser "
    "that knows the future wind from the moment it is first felt ends at 0.34-0.37 m (|ψ| ≤ 5°, "
    "altitude 1.5 ± 0.3 m). `rgblimp tune --configurations 200 --seeds 0,1,2`: no MPC "
    "configuration meets it; |ψ| ≤ 7.8° costs final |y| ≥ 0.79 m, |y| < 0.35 m costs |ψ| ≥ 29°. "
    "Remove this marker when it passes",
)
def test_mhe_mpc_holds_heading_within_5_deg_and_ends_within_0p35_m(crosswind_flights):
    mpc = crosswind_flights["mhe-mpc-fast"].metrics
    assert mpc.max_abs_psi_deg < 5.0
    assert abs(mpc.final_y_m) < 0.35


@pytest.mark.parametrize("direction_deg", [0, 90, 225])
def test_mhe_wind_estimate_within_0p1_mps_2_s_after_a_constant_wind_starts(direction_deg):
    from station.flight.catalogue import make_pair

    a = np.radians(direction_deg)
    estimator, controller = make_pair("mhe-mpc-fast", PARAMS)
    estimator.setup()
    controller.setup()
    settings = FlightSettings(
        wind=f"uniform:{np.cos(a):.6f},{np.sin(a):.6f},0",
        wind_start_s=2.0,
        time_limit_s=6.0,
        arena_length_m=math.inf,
        lateral_limit_m=50.0,
    )
    result = run_flight(PARAMS, estimator, controller, settings)
    assert result.exit_reason == "time-limit"
    error = np.linalg.norm(result.wind_hat_ned_mps - result.wind_true_ned_mps, axis=1)
    settled = result.t_s >= settings.wind_start_s + 2.0
    assert error[settled].max() < 0.1


def _fly_pair(name, **settings):
    from station.flight.catalogue import make_pair

    estimator, controller = make_pair(name, PARAMS)
    estimator.setup()
    controller.setup()
    return run_flight(PARAMS, estimator, controller, FlightSettings(**settings))


def test_lqr_preset_holds_altitude_in_calm_air_where_the_paper_form_sinks():
    lqr = _fly_pair("mhe-mpc-fast-lqr", wind="calm")
    paper = _fly_pair("mhe-mpc-fast", wind="calm")
    assert lqr.exit_reason == "arena-end"
    error_m = np.abs(-lqr.x_true[:, 2] - 1.5)
    controlled = lqr.controlled
    # The take-off (1 s at 10 gf from rest) leaves it 0.11 m low and sinking at 0.19 m/s.
    assert error_m[controlled].max() < 0.25
    assert error_m[lqr.t_s >= 4.0].max() < 0.1
    assert np.min(-paper.x_true[paper.t_s >= 4.0, 2]) < 1.5 - 0.3  # the paper form sinks
    assert lqr.metrics.closed_loop_cost < 0.5 * paper.metrics.closed_loop_cost
    assert not any(s is not None and not s.success for s in lqr.controller_stats)


def test_lqr_preset_keeps_off_the_floor_for_60_s_in_the_repeated_crosswind():
    result = _fly_pair(
        "mhe-mpc-fast-lqr",
        wind="crosswind-1.0",
        wind_repeat_m=6.0,
        arena_length_m=math.inf,
        time_limit_s=60.0,
    )
    assert result.exit_reason == "time-limit"
    assert np.min(-result.x_true[result.t_s >= 1.0, 2]) > 1.0


@pytest.mark.parametrize("rate_hz", [120.0, 240.0])
def test_a_faster_mocap_such_as_motive_at_120_or_240_hz_flies_the_same_flight(rate_hz):
    # The station takes the newest pose each 25 ms tick; Motive streams 120-240 Hz (NatNet source).
    from sim_device.mocap import MocapEmulatorConfig

    base = _fly_pair("mhe-mpc-fast", wind="calm")
    fast = _fly_pair("mhe-mpc-fast", wind="calm", mocap=MocapEmulatorConfig(rate_hz=rate_hz))
    assert fast.exit_reason == base.exit_reason == "arena-end"
    expected_frames = rate_hz * (fast.t_s[-1] + MOCAP_LEAD_S)  # it streams before the release
    assert abs(fast.mocap_frames_received - expected_frames) < 0.02 * expected_frames
    failures = [s for s in fast.controller_stats + fast.estimator_stats if s and not s.success]
    assert not failures
    assert abs(fast.metrics.final_y_m) < 0.05 and fast.metrics.rmse_y_m < 0.03
    assert fast.metrics.closed_loop_cost == pytest.approx(base.metrics.closed_loop_cost, rel=0.05)
