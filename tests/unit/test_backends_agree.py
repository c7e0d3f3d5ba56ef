"""The fast back end and the do-mpc reference solve the same problems: snapshot comparisons.

One converged solve each: IPOPT (through do-mpc) against the fast back end iterated to
convergence (Gauss-Newton SQP, `iterations=50`, stops when the step is below 1e-9). Also: a
reference solve that fails (IPOPT iteration limit 0) gives a status and a finite command.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from station.common.lifecycle import StateEstimate
from station.control.mpc import Mpc
from station.model.dynamics import VehicleModel
from station.params.vehicle import GF_TO_N, load_vehicle
from station.problems import ocp
from station.problems.backends.types import MheWindow
from station.problems.ocp import MheSettings, MpcSettings, SolverSettings

pytest.importorskip("do_mpc")


@pytest.fixture(scope="module")
def params():
    return load_vehicle("rgblimp-q")


def _snapshot_states() -> list[tuple[np.ndarray, np.ndarray]]:
    offset = np.zeros(12)
    offset[1], offset[2], offset[5], offset[6] = 0.4, -1.4, np.deg2rad(8.0), 0.9
    turning = offset.copy()
    turning[3], turning[11], turning[8] = np.deg2rad(6.0), 0.2, 0.05
    return [(offset, np.array([0.0, 0.5, 0.0])), (turning, np.array([-0.8, 0.3, 0.0]))]


@pytest.mark.parametrize(
    "settings",
    [
        MpcSettings(),
        ocp.lqr_mpc_settings(),
        ocp.lqr_mpc_settings(terminal_cost="lqr-longitudinal", trim_input_weights=(50, 20, 0)),
    ],
    ids=["paper", "lqr-preset", "lqr-longitudinal-trim"],
)
def test_mpc_fast_and_reference_reach_the_same_solution(params, settings):
    from station.problems.backends.dompc import DompcMpc
    from station.problems.backends.fast import FastMpc

    fast, reference = FastMpc(params, settings), DompcMpc(params, settings)
    u_prev = np.array([10 * GF_TO_N, 0.002, -0.004])
    for x0, wind in _snapshot_states():
        fast.reset()
        reference.reset()
        a = fast.solve(x0, wind, u_prev, iterations=50)
        b = reference.solve(x0, wind, u_prev)
        assert a.success and b.success
        np.testing.assert_allclose(a.u, b.u, atol=2e-6)
        np.testing.assert_allclose(a.x, b.x, atol=2e-6)


def _mhe_window(params, settings: MheSettings, seed: int) -> MheWindow:
    rng = np.random.default_rng(seed)
    truth = VehicleModel(params, saturate=False).discrete(settings.dt_s, 4)
    n = settings.horizon
    x = np.zeros(12)
    x[2], x[6], x[5] = -1.5, 1.0, 0.1
    # Inside the aerodynamic fits (|β| < 0.3 rad): the saturated model is flat beyond them.
    wind = np.array([0.2, 0.3, 0.0])
    u = np.array([10 * GF_TO_N, 0.005, -0.01])
    xs = [x]
    for _ in range(n):
        xs.append(np.asarray(truth(xs[-1], u, wind)).ravel())
    xs = np.array(xs)
    sigma = np.r_[[0.8e-3] * 3, [np.deg2rad(0.1)] * 3]
    poses = xs[1:, :6] + sigma * rng.standard_normal((n, 6))
    # Priors near the truth, as when the window has been running (the previous solution).
    prior = xs[0] + np.r_[[0.002] * 3, [0.005] * 3, [0.02] * 3, [0.01] * 3]
    weights = np.ones(n)
    weights[:3] = 0.0  # start-up slots without measurements
    return MheWindow(prior, wind - 0.1, poses, np.tile(u, (n, 1)), weights, restart=True)


def test_mhe_fast_and_reference_reach_the_same_solution(params):
    from station.problems.backends.dompc import DompcMhe
    from station.problems.backends.fast import FastMhe

    settings = MheSettings()
    fast, reference = FastMhe(params, settings), DompcMhe(params, settings)
    for seed in (1, 2):
        window = _mhe_window(params, settings, seed)
        reference.reset()
        a = fast.solve(window, iterations=50)
        b = reference.solve(window)
        assert a.success and b.success
        np.testing.assert_allclose(a.wind_ned_mps, b.wind_ned_mps, atol=1e-5)
        np.testing.assert_allclose(a.x, b.x, atol=1e-5)


def test_a_failed_reference_solve_is_a_status_and_a_safe_command(params):
    settings = MpcSettings(solver=SolverSettings(backend="dompc", ipopt_max_iter=0))
    mpc = Mpc(params, settings)
    mpc.setup()
    x0, wind = _snapshot_states()[0]
    out = mpc.step(StateEstimate(x0, wind), 0.0)
    assert not out.stats.success and out.stats.status != "ok"
    lo, hi = (np.array(b) for b in params.input_bounds_si())
    assert np.all(np.isfinite(out.u)) and np.all(out.u >= lo) and np.all(out.u <= hi)
    np.testing.assert_allclose(out.u, mpc.default_command())


def test_paper_weights_are_the_defaults():
    mhe, mpc = MheSettings(), MpcSettings()
    assert (mhe.horizon, mhe.arrival_state_weight, mhe.wind_prior_weight, mhe.pose_weight) == (
        20, 10.0, 50.0, 5.0)  # fmt: skip
    assert mpc.state_weights == (0, 10, 10, 0, 0, 100, 0, 0, 0, 5, 5, 5)
    assert mpc.input_rate_weights == (200.0, 300.0, 300.0) and mpc.horizon == 20
    literal = replace(mpc, thrust_mode="paper")
    np.testing.assert_allclose(ocp.mpc_state_weights(literal), literal.state_weights)


def test_the_fast_mhe_costs_a_diverged_rollout_as_infinite_without_a_warning(params):
    # The line search tries steps whose rollout can overflow (a vehicle tumbling at a release in
    # a side wind); such a step must lose to any finite one, silently.
    import warnings

    from station.problems.backends.fast import FastMhe

    settings = MheSettings()
    fast = FastMhe(params, settings)
    window = _mhe_window(params, settings, 1)
    theta = np.concatenate([window.x_prior, window.wind_prior])
    xs = fast.trajectory(theta, window.inputs.T)[0].copy()
    assert np.isfinite(fast.cost(theta, xs, window))
    for thrown in (1e200, np.inf):  # overflows when squared; infinite (0 · inf in a start slot)
        xs[:6, 1:] = thrown
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert fast.cost(theta, xs, window) == np.inf
