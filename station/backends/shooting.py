"""Single-shooting pieces of the fast back ends: one compiled rollout, condensing, a box QP.

`Rollout` simulates the RK4 model along a horizon and returns, in the same call, the stage
Jacobians A_k = ∂F/∂x, B_k = ∂F/∂u, E_k = ∂F/∂w (one generated-C function, `mapaccum` over the
stages). Chaining them gives the sensitivities of the trajectory to the decision variables, so
the Gauss-Newton QP of the MPC (60 inputs) and of the MHE (x_0 and the wind: 15 unknowns) are
small dense problems. Those are solved here in numpy: the MHE's by one linear solve, the MPC's
by a primal active-set method for box constraints, warm-started from the previous active set.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from station import codegen
from station.model import NU, NW, NX


class Rollout:
    """X, A, B, E = rollout(x0, U (3×n), W (3×n)); X is (12, n+1), A (12, 12n), B/E (12, 3n)."""

    def __init__(self, step: ca.Function, horizon: int, name: str, *, use_codegen: bool):
        x, u, w = ca.SX.sym("x", NX), ca.SX.sym("u", NU), ca.SX.sym("w", NW)
        xn = step(x, u, w)
        stage = ca.Function(
            f"{name}_stage",
            [x, u, w],
            [xn, ca.densify(ca.jacobian(xn, x)), ca.densify(ca.jacobian(xn, u)),
             ca.densify(ca.jacobian(xn, w))],
        )  # fmt: skip
        acc = stage.mapaccum(horizon)
        x0 = ca.MX.sym("x0", NX)
        us, ws = ca.MX.sym("U", NU, horizon), ca.MX.sym("W", NW, horizon)
        xs, a, b, e = acc(x0, us, ws)
        fn = ca.Function(name, [x0, us, ws], [ca.horzcat(x0, xs), a, b, e])
        self.horizon = horizon
        self._fn = codegen.BufferedCall(codegen.compiled(fn) if use_codegen else fn)

    def __call__(
        self, x0: np.ndarray, u: np.ndarray, w: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        n = self.horizon
        xs, a, b, e = self._fn(x0, u, w)
        # (12, 12n) column blocks -> (n, 12, 12)
        a = a.reshape(NX, n, NX).transpose(1, 0, 2)
        b = b.reshape(NX, n, NU).transpose(1, 0, 2)
        e = e.reshape(NX, n, NW).transpose(1, 0, 2)
        return xs.copy(), a.copy(), b.copy(), e.copy()


def input_sensitivities(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """G (n+1, 12, 3n): ∂x_k/∂(u_0..u_{n−1}) for x_0 fixed."""
    n = a.shape[0]
    g = np.zeros((n + 1, NX, NU * n))
    for k in range(n):
        g[k + 1] = a[k] @ g[k]
        g[k + 1][:, NU * k : NU * (k + 1)] += b[k]
    return g


def initial_sensitivities(a: np.ndarray, e: np.ndarray) -> np.ndarray:
    """S (n+1, 12, 15): ∂x_k/∂(x_0, w) with w held constant along the horizon."""
    n = a.shape[0]
    s = np.zeros((n + 1, NX, NX + NW))
    s[0][:, :NX] = np.eye(NX)
    for k in range(n):
        s[k + 1] = a[k] @ s[k]
        s[k + 1][:, NX:] += e[k]
    return s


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
