"""Real-time iteration for stage-structured optimal control problems, QPs solved by HPIPM.

The problem (both the MHE and the MPC fit it):

    min  J(z_0..z_N, u_0..u_{N-1}; P)  +  Σ_k  l1ᵀ s_k + ½ l2 ‖s_k‖²
    s.t. z_{k+1} = Φ(z_k, u_k, p_k)                    (nonlinear dynamics, RK4)
         lb ≤ S z_{k+1} + s_k,  S z_{k+1} − s_k ≤ ub,  s_k ≥ 0     (soft state bounds)
         u_lo ≤ u_k ≤ u_hi,   z_0 = z_fix (optional)

with J quadratic in (z, u), so the Gauss-Newton Hessian is J's exact Hessian. One SQP step
linearises Φ around the current guess and solves the QP in the absolute variables; the QP's
solution is the new guess (full step). Run once per tick warm-started from the shifted previous
solution, this is the real-time iteration; run to convergence it solves the NLP.

The stage function (Φ and its Jacobians) is evaluated for all stages by one `Function.map`; the
QP data (H, g, A, bounds) come out of one function that can be compiled to C
(station.model.codegen); HPIPM (through CasADi's conic interface) exploits the stage structure with
a Riccati recursion. The ordering HPIPM needs: variables [z_0, v_0, z_1, v_1, ..., z_N] with v_k =
[u_k, s_k], and constraints [gap_0, lincon_0, gap_1, lincon_1, ...] where gap_k = A z_k + B v_k −
z_{k+1}.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from station.model import codegen

INF = 1e8
"""What HPIPM takes for an infinite bound."""
_REGULARISATION = 1e-8
"""Added to H's diagonal: keeps the Riccati factorisation positive definite where the cost
leaves a direction flat (e.g. unweighted positions); its effect on the solution is ~1e-8."""

CostBuilder = Callable[[list[ca.SX], list[ca.SX], ca.SX], ca.SX]
"""(z_0..z_N, u_0..u_{N-1}, P) -> scalar cost, quadratic in z and u."""


@dataclass(frozen=True)
class StagedProblem:
    name: str
    horizon: int
    nz: int
    nu: int
    n_stage_param: int
    n_cost_param: int
    dynamics: ca.Function
    """Φ(z, u, p) -> z_next."""
    cost: CostBuilder
    bounded: tuple[int, ...]
    """Indices of z with soft bounds (applied to z_1..z_N)."""
    lb: np.ndarray
    ub: np.ndarray
    u_lo: np.ndarray
    u_hi: np.ndarray
    fix_first_state: bool
    soft_l1: float
    soft_l2: float


@dataclass
class QpResult:
    z: np.ndarray
    """(nz, N+1)"""
    u: np.ndarray
    """(nu, N)"""
    slack_max: float
    success: bool
    status: str
    qp_iterations: int


class RtiSolver:
    """Gauss-Newton SQP steps of a `StagedProblem`, QPs by HPIPM."""

    def __init__(self, problem: StagedProblem, *, use_codegen: bool, qp_max_iter: int = 50):
        self.problem = problem
        pr = problem
        n, nz, nu, ns = pr.horizon, pr.nz, pr.nu, len(pr.bounded)
        self.ns = ns
        nv = nu + ns
        self._nv = nv

        # -- one stage: Φ and its Jacobians, mapped over the horizon --------------------------
        z, u, p = ca.SX.sym("z", nz), ca.SX.sym("u", nu), ca.SX.sym("p", pr.n_stage_param)
        phi = pr.dynamics(z, u, p)
        stage = ca.Function(
            f"{pr.name}_stage",
            [z, u, p],
            [phi, ca.densify(ca.jacobian(phi, z)), ca.densify(ca.jacobian(phi, u))],
        )
        stage_map = stage.map(n)

        # -- the cost's quadratic form: H constant in z, u (may depend on P) and g(P) ---------
        zs = [ca.SX.sym(f"z{k}", nz) for k in range(n + 1)]
        us = [ca.SX.sym(f"u{k}", nu) for k in range(n)]
        ss = [ca.SX.sym(f"s{k}", ns) for k in range(n)]
        cp = ca.SX.sym("P", pr.n_cost_param)
        slack_cost = sum(pr.soft_l1 * ca.sum1(s) + 0.5 * pr.soft_l2 * ca.sumsqr(s) for s in ss)
        total = pr.cost(zs, us, cp) + slack_cost
        y = ca.vertcat(*[ca.vertcat(zs[k], us[k], ss[k]) for k in range(n)], zs[n])
        hess, grad = ca.hessian(total, y)
        zero = ca.DM.zeros(y.shape[0])
        hess = ca.substitute(hess, y, zero) + _REGULARISATION * ca.DM.eye(y.shape[0])
        grad = ca.substitute(grad, y, zero)
        if ca.depends_on(ca.densify(hess), y):
            raise ValueError(f"{pr.name}: the cost is not quadratic in the states and inputs")
        cost_qp = ca.Function(f"{pr.name}_cost", [cp], [hess, grad])
        self.ny = y.shape[0]

        # -- the QP data from the linearisation --------------------------------------------
        zbar = ca.MX.sym("zbar", nz, n + 1)
        ubar = ca.MX.sym("ubar", nu, n)
        pst = ca.MX.sym("pst", pr.n_stage_param, n)
        pcost = ca.MX.sym("pcost", pr.n_cost_param)
        zfix = ca.MX.sym("zfix", nz)
        znext, a_all, b_all = stage_map(zbar[:, :n], ubar, pst)
        sel = np.zeros((ns, nz))
        sel[np.arange(ns), list(pr.bounded)] = 1.0
        rows: list[ca.MX] = []
        # numpy @ MX is an MX at run time (numpy defers to CasADi), an ndarray to numpy's stubs.
        lba: list[ca.MX | ca.DM | np.ndarray] = []
        uba: list[ca.MX | ca.DM | np.ndarray] = []
        eye_ns = ca.DM.eye(ns)
        for k in range(n):
            a_k = a_all[:, k * nz : (k + 1) * nz]
            b_k = b_all[:, k * nu : (k + 1) * nu]
            c_k = znext[:, k] - a_k @ zbar[:, k] - b_k @ ubar[:, k]
            before = [ca.MX(nz, nz + nv)] * k
            row_gap = ca.horzcat(*before, a_k, b_k, ca.MX(nz, ns), -ca.DM.eye(nz))
            sa, sb = ca.mtimes(sel, a_k), ca.mtimes(sel, b_k)
            row_lo = ca.horzcat(*([ca.MX(ns, nz + nv)] * k), sa, sb, eye_ns)
            row_hi = ca.horzcat(*([ca.MX(ns, nz + nv)] * k), sa, sb, -eye_ns)
            rows += [row_gap, row_lo, row_hi]
            lba += [-c_k, pr.lb - sel @ c_k, -INF * ca.DM.ones(ns)]
            uba += [-c_k, INF * ca.DM.ones(ns), pr.ub - sel @ c_k]
        width = self.ny
        rows = [ca.horzcat(r, ca.MX(r.shape[0], width - r.shape[1])) for r in rows]
        a_qp = ca.vertcat(*rows)
        hess_qp, grad_qp = cost_qp(pcost)
        lbx, ubx = self._variable_bounds(zfix)
        build = ca.Function(
            f"{pr.name}_qp",
            [zbar, ubar, pst, pcost, zfix],
            [hess_qp, grad_qp, a_qp, ca.vertcat(*lba), ca.vertcat(*uba), lbx, ubx],
            ["zbar", "ubar", "pst", "pcost", "zfix"],
            ["h", "g", "a", "lba", "uba", "lbx", "ubx"],
        )
        self._build = codegen.compiled(build) if use_codegen else build
        self._qp = ca.conic(
            f"{pr.name}_hpipm",
            "hpipm",
            {"h": build.sparsity_out("h"), "a": build.sparsity_out("a")},
            {
                "N": n,
                "nx": [nz] * (n + 1),
                "nu": [nv] * n + [0],
                "ng": [2 * ns] * n + [0],
                "inf": INF,
                "error_on_fail": False,
                "hpipm": {"iter_max": qp_max_iter, "mode": "speed_abs"},
            },
        )

    def _variable_bounds(self, zfix: ca.MX) -> tuple[ca.MX, ca.MX]:
        pr, ns = self.problem, self.ns
        free = INF * ca.DM.ones(pr.nz)
        lo: list[ca.MX | ca.DM]
        hi: list[ca.MX | ca.DM]
        if pr.fix_first_state:
            lo, hi = [zfix], [zfix]
        else:
            lo, hi = [-free], [free]
        for k in range(pr.horizon):
            lo.append(ca.vertcat(ca.DM(pr.u_lo), ca.DM.zeros(ns)))
            hi.append(ca.vertcat(ca.DM(pr.u_hi), INF * ca.DM.ones(ns)))
            if k < pr.horizon - 1:
                lo.append(-free)
                hi.append(free)
        lo.append(-free)
        hi.append(free)
        return ca.vertcat(*lo), ca.vertcat(*hi)

    def step(
        self,
        z_guess: np.ndarray,
        u_guess: np.ndarray,
        stage_params: np.ndarray,
        cost_params: np.ndarray,
        z_fix: np.ndarray,
    ) -> QpResult:
        """One Gauss-Newton SQP step from the guess; the QP's solution is the new guess."""
        pr = self.problem
        n, nz, nu, nv = pr.horizon, pr.nz, pr.nu, self._nv
        h, g, a, lba, uba, lbx, ubx = self._build(
            z_guess, u_guess, stage_params, cost_params, z_fix
        )
        sol = self._qp(h=h, g=g, a=a, lba=lba, uba=uba, lbx=lbx, ubx=ubx)
        stats = self._qp.stats()
        y = np.asarray(sol["x"]).ravel()
        stride = nz + nv
        z = np.empty((nz, n + 1))
        u = np.empty((nu, n))
        slack_max = 0.0
        for k in range(n):
            block = y[k * stride : (k + 1) * stride]
            z[:, k] = block[:nz]
            u[:, k] = block[nz : nz + nu]
            if self.ns:
                slack_max = max(slack_max, float(np.max(block[nz + nu :])))
        z[:, n] = y[n * stride :]
        ok = bool(stats.get("success", False)) and bool(np.all(np.isfinite(y)))
        status = "ok" if ok else str(stats.get("return_status", "qp failed"))
        return QpResult(z, u, slack_max, ok, status, int(stats.get("iter_count", 0)))
