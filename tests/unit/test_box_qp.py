"""The box-constrained QP of the fast MPC: optimality (KKT) on random problems, warm starts."""

from __future__ import annotations

import numpy as np
import pytest

from station.problems.backends.shooting import box_qp


def _problem(rng: np.random.Generator, n: int):
    m = rng.standard_normal((n, n))
    h = m @ m.T + 0.1 * np.eye(n)
    f = 3.0 * rng.standard_normal(n)
    lo = -rng.uniform(0.1, 1.0, n)
    hi = rng.uniform(0.1, 1.0, n)
    return h, f, lo, hi


def _assert_kkt(h, f, lo, hi, x, tol=1e-8):
    assert np.all(x >= lo - tol) and np.all(x <= hi + tol)
    grad = h @ x + f
    free = (x > lo + tol) & (x < hi - tol)
    assert np.abs(grad[free]).max(initial=0.0) < tol * max(1.0, np.abs(grad).max())
    assert np.all(grad[np.abs(x - lo) <= tol] >= -tol)  # at a lower bound: pushing down
    assert np.all(grad[np.abs(x - hi) <= tol] <= tol)


@pytest.mark.parametrize("seed", range(8))
def test_solution_satisfies_the_kkt_conditions(seed):
    rng = np.random.default_rng(seed)
    h, f, lo, hi = _problem(rng, 60)
    res = box_qp(h, f, lo, hi)
    assert res.converged
    _assert_kkt(h, f, lo, hi, res.x)


def test_warm_start_from_the_active_set_is_quick_and_the_same():
    rng = np.random.default_rng(42)
    h, f, lo, hi = _problem(rng, 60)
    cold = box_qp(h, f, lo, hi)
    warm = box_qp(h, f, lo, hi, cold.active)
    np.testing.assert_allclose(warm.x, cold.x, atol=1e-10)
    assert warm.iterations <= 2 < cold.iterations


def test_fixed_variables_stay_fixed():
    h, f = np.eye(3), np.array([1.0, -1.0, 0.5])
    lo, hi = np.array([0.2, -1.0, -1.0]), np.array([0.2, 1.0, 1.0])
    res = box_qp(h, f, lo, hi)
    np.testing.assert_allclose(res.x, [0.2, 1.0, -0.5])
