"""Trajectories and their sensitivities for the condensed Gauss-Newton QPs, in generated C.

Single shooting: one call simulates the RK4 model along the horizon (`mapaccum` of one stage
function that also returns the stage Jacobians A_k = ∂F/∂x, B_k = ∂F/∂u, E_k = ∂F/∂w) and chains
the Jacobians into the trajectory's sensitivities to the decision variables (CasADi keeps the
structural zeros of the lower-triangular input sensitivities). The QP's Hessian and gradient
are then a few BLAS products in numpy (`station.problems.backends.fast`): that split is faster
than forming them in the generated C as well (docs/experiments.md, Solver back ends), and it keeps
the weights out of the compiled library (one build serves every tuning).

MPC: decision U = (u_0..u_{M−1}); returns X̄ (12, M+1) and G = ∂(x_1..x_M)/∂U (12M, 3M)
(`mpc_rollout`: X̄ alone).
MHE: decision θ = (x_0, v_w); returns X̄ (12, N+1) and S = ∂(x_0..x_N)/∂θ (12(N+1), 15).
"""

from __future__ import annotations

import casadi as ca

from station.model import codegen
from station.model.dynamics import NU, NW, NX


def _stage(step: ca.Function, name: str) -> ca.Function:
    x, u, w = ca.SX.sym("x", NX), ca.SX.sym("u", NU), ca.SX.sym("w", NW)
    xn = step(x, u, w)
    jac = [ca.densify(ca.jacobian(xn, v)) for v in (x, u, w)]
    return ca.Function(f"{name}_stage", [x, u, w], [xn, *jac])


def _build(fn: ca.Function, use_codegen: bool) -> codegen.BufferedCall:
    return codegen.BufferedCall(codegen.compiled(fn) if use_codegen else fn)


def mpc_trajectory(step: ca.Function, horizon: int, *, use_codegen: bool) -> codegen.BufferedCall:
    """(x0, U (3, M), W (3, M)) -> (X̄ (12, M+1), G (12M, 3M))."""
    m = horizon
    name = f"mpc_trajectory_n{m}"
    acc = _stage(step, name).mapaccum(m)
    x0, us, ws = ca.MX.sym("x0", NX), ca.MX.sym("U", NU, m), ca.MX.sym("W", NW, m)
    xs, a, b, _e = acc(x0, us, ws)
    blocks: list[ca.MX] = []
    g_k = ca.MX(NX, NU * m)
    for k in range(m):
        place = ca.horzcat(
            ca.MX(NX, NU * k), b[:, NU * k : NU * (k + 1)], ca.MX(NX, NU * (m - k - 1))
        )
        g_k = ca.mtimes(a[:, NX * k : NX * (k + 1)], g_k) + place
        blocks.append(g_k)
    outputs = [ca.horzcat(x0, xs), ca.densify(ca.vertcat(*blocks))]
    return _build(ca.Function(name, [x0, us, ws], outputs), use_codegen)


def mpc_rollout(step: ca.Function, horizon: int, *, use_codegen: bool) -> codegen.BufferedCall:
    """(x0, U (3, M), W (3, M)) -> [X̄ (12, M+1)]: the trajectory alone, without G (a plan
    costed, not linearised)."""
    name = f"mpc_rollout_n{horizon}"
    x0, us, ws = ca.MX.sym("x0", NX), ca.MX.sym("U", NU, horizon), ca.MX.sym("W", NW, horizon)
    xs = step.mapaccum(horizon)(x0, us, ws)
    return _build(ca.Function(name, [x0, us, ws], [ca.horzcat(x0, xs)]), use_codegen)


def mhe_trajectory(step: ca.Function, horizon: int, *, use_codegen: bool) -> codegen.BufferedCall:
    """(θ = (x_0, v_w), U (3, N)) -> (X̄ (12, N+1), S (12(N+1), 15)), v_w held constant."""
    n = horizon
    name = f"mhe_trajectory_n{n}"
    acc = _stage(step, name).mapaccum(n)
    theta, us = ca.MX.sym("theta", NX + NW), ca.MX.sym("U", NU, n)
    xs, a, _b, e = acc(theta[:NX], us, ca.repmat(theta[NX:], 1, n))
    s_k: ca.MX | ca.DM = ca.horzcat(ca.DM.eye(NX), ca.DM.zeros(NX, NW))
    blocks = [s_k]
    for k in range(n):
        s_k = ca.mtimes(a[:, NX * k : NX * (k + 1)], s_k)
        s_k = s_k + ca.horzcat(ca.DM.zeros(NX, NX), e[:, NW * k : NW * (k + 1)])
        blocks.append(s_k)
    outputs = [ca.horzcat(theta[:NX], xs), ca.densify(ca.vertcat(*blocks))]
    return _build(ca.Function(name, [theta, us], outputs), use_codegen)
