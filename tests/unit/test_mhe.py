"""MHE: wind recovery from several directions, start-up, dropouts and solver trouble.

Truth: the controller's own RK4 model (4 substeps per sample, α/β unsaturated), pose noise 0.8 mm
RMS per position axis and 0.1° RMS per Euler angle, the paper's open-loop command (F = 10 gf).
"""

from __future__ import annotations

import numpy as np
import pytest

from station.common.lifecycle import ControlOutput
from station.estimation.mhe import Mhe
from station.params.vehicle import GF_TO_N, load_vehicle
from station.problems.ocp import MheSettings
from tests.unit.model_loop import ModelFlight, fly

OPEN_LOOP_U = np.array([10 * GF_TO_N, 0.0, 0.0])


class ConstantCommand:
    def setup(self) -> None:
        pass

    def step(self, estimate, t_s: float) -> ControlOutput:
        return ControlOutput(OPEN_LOOP_U.copy())


@pytest.fixture(scope="module")
def params():
    return load_vehicle("rgblimp-q")


@pytest.fixture
def mhe(params):
    est = Mhe(params, MheSettings())
    est.setup()
    return est


@pytest.mark.parametrize("direction_deg", [0, 90, 180, 225])
def test_recovers_a_constant_wind_within_two_seconds(params, mhe, direction_deg):
    heading = np.deg2rad(direction_deg)
    wind = (np.cos(heading), np.sin(heading), 0.0)
    flight = ModelFlight(duration_s=4.5, wind_ned_mps=wind, wind_start_s=1.0, seed=direction_deg)
    rec = fly(params, mhe, ConstantCommand(), flight)
    error = np.linalg.norm(rec.wind_hat - rec.wind_true, axis=1)
    settled = rec.t_s >= flight.wind_start_s + 2.0
    assert error[settled].max() < 0.1, f"wind error {error[settled].max():.3f} m/s after 2 s"
    assert all(rec.mhe_ok)


def test_tracks_the_state_from_the_first_pose(params, mhe):
    rec = fly(params, mhe, ConstantCommand(), ModelFlight(duration_s=1.5, wind_ned_mps=(0, 0, 0)))
    assert np.all(np.isfinite(rec.x_hat))
    assert np.abs(rec.x_hat[0, :3] - rec.x_true[0, :3]).max() < 0.01
    # After the window has filled, the unmeasured velocities are estimated too.
    late = rec.t_s >= 1.0
    assert np.abs(rec.x_hat[late, 6:9] - rec.x_true[late, 6:9]).max() < 0.05


def test_the_wind_is_ready_once_the_window_is_full_again_after_a_reset(params, mhe):
    n = mhe.settings.horizon
    x_pose = np.array([0.0, 0.0, -1.5, 0.0, 0.0, 0.0])
    for _ in range(2):
        ready = [
            mhe.step(x_pose + [0.025 * k, 0, 0, 0, 0, 0], OPEN_LOOP_U, 0.025 * k).wind_ready
            for k in range(n + 3)
        ]
        assert ready == [False] * (n - 1) + [True] * 4
        mhe.reset()


def test_a_non_finite_pose_is_a_dropout_not_a_crash(params, mhe):
    x_pose = np.array([0.0, 0.0, -1.5, 0.0, 0.0, 0.0])
    for k in range(10):
        est = mhe.step(x_pose + [0.025 * k, 0, 0, 0, 0, 0], OPEN_LOOP_U, 0.025 * k)
        assert est.stats.success
    bad = mhe.step(np.full(6, np.nan), OPEN_LOOP_U, 0.25)
    assert not bad.stats.success and "measurement" in bad.stats.status
    assert np.all(np.isfinite(bad.x)) and np.all(np.isfinite(bad.wind_ned_mps))
    nan_u = mhe.step(x_pose + [0.275, 0, 0, 0, 0, 0], np.array([np.nan, 0, 0]), 0.275)
    assert not nan_u.stats.success and np.all(np.isfinite(nan_u.x))
    good = mhe.step(x_pose + [0.3, 0, 0, 0, 0, 0], OPEN_LOOP_U, 0.3)
    assert good.stats.success


def test_a_glitched_pose_is_rejected_and_a_real_jump_restarts(params, mhe):
    pose = np.array([0.0, 0.0, -1.5, 0.0, 0.0, 0.0])
    first = mhe.step(pose, OPEN_LOOP_U, 0.0)
    absurd = mhe.step(np.full(6, 1e200), OPEN_LOOP_U, 0.025)
    assert not absurd.stats.success and "rejected" in absurd.stats.status
    assert np.all(np.isfinite(absurd.x)) and np.all(np.isfinite(absurd.wind_ned_mps))
    assert np.abs(absurd.x[:3] - first.x[:3]).max() < 0.1
    again = mhe.step(pose + [0.05, 0, 0, 0, 0, 0], OPEN_LOOP_U, 0.05)
    assert again.stats.success and np.all(np.isfinite(again.x))
    moved = pose + [3.0, 0, 0, 0, 0, 0]
    results = [mhe.step(moved, OPEN_LOOP_U, 0.075 + 0.025 * k) for k in range(30)]
    assert "restarted" in " ".join(r.stats.status for r in results)
    assert results[-1].stats.success
    assert abs(results[-1].x[0] - moved[0]) < 0.05


def test_the_paper_speed_bound_is_softened_and_held(params):
    # A 1 m/s tailwind takes the ground-relative forward speed to about 2 m/s: with the
    # paper's bound v_x ≤ 1.5 switched on, the estimate is held near the bound (a quadratic
    # penalty of 1e6: here about 0.03 m/s over it, against 5e6-weighted poses).
    mhe = Mhe(params, MheSettings(bound_speed=True))
    mhe.setup()
    statuses = []
    original = mhe.step

    def step(*args):
        est = original(*args)
        statuses.append(est.stats.status)
        return est

    mhe.step = step
    rec = fly(params, mhe, ConstantCommand(), ModelFlight(duration_s=3.0, wind_ned_mps=(1, 0, 0)))
    assert any("softened" in s for s in statuses)
    assert rec.x_hat[:, 6].max() < 1.55 and rec.x_true[:, 6].max() > 1.8


class TurningCommand(ConstantCommand):
    """δy = +30 mm: a steady turn of about 28°/s (MODEL.md), past ψ = 90° within 4 s."""

    def step(self, estimate, t_s: float) -> ControlOutput:
        return ControlOutput(np.array([10 * GF_TO_N, 0.0, 0.030]))


def test_follows_a_turn_past_ninety_degrees_of_heading(params, mhe):
    # The paper's |e| ≤ 90° bounds the controller's arena, not where a vehicle may point: a
    # bounded heading made the estimator lose a real spiral flight by metres (issue 15).
    flight = ModelFlight(duration_s=7.0, wind_ned_mps=(0.0, 0.0, 0.0), seed=3)
    rec = fly(params, mhe, TurningCommand(), flight)
    past = rec.x_true[:, 5] > np.deg2rad(100)
    assert past.sum() > 40, "the turn never took the heading past 100°"
    heading_error = np.rad2deg(np.abs(rec.x_hat[past, 5] - rec.x_true[past, 5]))
    position_error = np.abs(rec.x_hat[past, :3] - rec.x_true[past, :3]).max()
    assert heading_error.max() < 1.0, f"heading off by {heading_error.max():.1f}° past 100°"
    assert position_error < 0.01, f"position off by {position_error * 1e3:.0f} mm past 100°"
