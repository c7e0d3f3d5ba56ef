"""The dense box-constrained QP of the fast MPC (its 60 inputs): a primal active-set method.

Warm-started from the previous tick's active set, it usually finishes in one or two equality
solves (numpy); it returns the exact solution of the QP, not an approximation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class BoxQpResult:
    x: np.ndarray
    iterations: int
    converged: bool
    active: np.ndarray
    """-1 at lower bound, +1 at upper bound, 0 free."""


def box_qp(
    h: np.ndarray,
    f: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    active: np.ndarray | None = None,
    max_iter: int = 100,
) -> BoxQpResult:
    """min ½xᵀHx + fᵀx s.t. lo ≤ x ≤ hi, H positive definite: primal active set.

    Start from the given active set (warm start); each iteration solves the equality QP on the
    free variables, steps to the first blocking bound, or frees the bound with the most negative
    multiplier. Terminates at the exact solution of the QP (finitely many active sets).
    """
    n = f.size
    state = np.zeros(n, dtype=int) if active is None else active.copy()
    x = np.where(state < 0, lo, np.where(state > 0, hi, 0.0))
    # A feasible start: the free variables at the clipped unconstrained minimiser of their set.
    free = state == 0
    if free.any():
        rhs = -(f[free] + h[np.ix_(free, ~free)] @ x[~free])
        x[free] = np.linalg.solve(h[np.ix_(free, free)], rhs)
    x = np.clip(x, lo, hi)
    state = np.where(x <= lo, -1, np.where(x >= hi, 1, 0))
    state[lo == hi] = -1
    for it in range(1, max_iter + 1):
        free = state == 0
        fixed = ~free
        x[fixed] = np.where(state[fixed] < 0, lo[fixed], hi[fixed])
        if free.any():
            rhs = -(f[free] + h[np.ix_(free, fixed)] @ x[fixed])
            target = np.linalg.solve(h[np.ix_(free, free)], rhs)
            step = target - x[free]
            lo_f, hi_f = lo[free], hi[free]
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.where(
                    step < 0,
                    (lo_f - x[free]) / step,
                    np.where(step > 0, (hi_f - x[free]) / step, np.inf),
                )
            j = int(np.argmin(ratio))
            if ratio[j] < 1.0:
                t = max(ratio[j], 0.0)
                x[free] += t * step
                idx = np.flatnonzero(free)[j]
                state[idx] = -1 if step[j] < 0 else 1
                continue
            x[free] = target
        grad = h @ x + f
        # Multipliers: at a lower bound need grad ≥ 0, at an upper bound grad ≤ 0.
        violation = np.where(state < 0, -grad, np.where(state > 0, grad, 0.0))
        violation[lo == hi] = 0.0
        worst = int(np.argmax(violation))
        if violation[worst] <= 1e-12 * max(1.0, float(np.max(np.abs(grad)))):
            return BoxQpResult(x, it, True, state)
        state[worst] = 0
    return BoxQpResult(x, max_iter, False, state)
