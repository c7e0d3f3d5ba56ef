"""The baselines' pose filter: body rates from poses, and dropouts."""

from __future__ import annotations

import math

import numpy as np

from station.estimation.pose_filter import PoseFilterEstimator


def _pose(t):
    # Flying at 1 m/s along a heading of 30°, turning at 0.2 rad/s, rolled 10°.
    psi = math.radians(30) + 0.2 * t
    return np.array([t * math.cos(psi), t * math.sin(psi), -1.5, math.radians(10), 0.0, psi])


def test_body_velocity_and_yaw_rate_from_noisy_poses():
    rng = np.random.default_rng(0)
    est = PoseFilterEstimator()
    errors = []
    for k in range(200):
        t = k * 0.025
        noisy = _pose(t) + np.concatenate([rng.normal(0, 0.8e-3, 3), rng.normal(0, 0.002, 3)])
        x = est.step(noisy, np.zeros(3), t).x
        if k > 10:
            errors.append(
                x[9:12] - [0, 0.2 * math.sin(math.radians(10)), 0.2 * math.cos(math.radians(10))]
            )
    assert np.sqrt(np.mean(np.array(errors) ** 2)) < 0.05
    # Ground speed 1 m/s-ish (the path is a spiral of growing radius), all in the body x-z plane.
    assert 0.9 < np.hypot(x[6], x[7]) < 1.6 and abs(x[8]) < 0.3


def test_dropouts_carry_the_pose_forward_and_the_first_tick_without_a_pose_fails():
    est = PoseFilterEstimator()
    first = est.step(np.full(6, np.nan), np.zeros(3), 0.0)
    assert not first.stats.success
    for k in range(1, 10):
        est.step(np.array([0.025 * k, 0, -1.5, 0, 0, 0]), np.zeros(3), 0.025 * k)
    gap = est.step(np.full(6, np.nan), np.zeros(3), 0.3)
    assert gap.stats.success
    np.testing.assert_allclose(gap.x[0], 0.3, atol=1e-9)
    np.testing.assert_allclose(gap.x[6], 1.0, atol=1e-9)
