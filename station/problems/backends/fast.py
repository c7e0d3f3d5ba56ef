"""The fast back ends: Gauss-Newton SQP (real-time iteration) on the condensed problems.

Both problems are solved in single shooting: the compiled rollout gives the trajectory and its
stage Jacobians in one call, chaining them gives the sensitivities, and the Gauss-Newton QP is
small and dense (MPC: the 60 inputs, box constraints, primal active set warm-started; MHE: x_0
and the wind, 15 unknowns, one linear solve). The costs are quadratic in states and inputs, so
the Gauss-Newton Hessian is the cost's exact Hessian. State bounds are checked on the step's
linearised trajectory; if a step would leave one, that tick's QP is solved instead by the
multiple-shooting QP with soft state bounds (HPIPM, `station.problems.backends.soft`), always
feasible. Per tick: shift the previous solution one sample, one SQP step (`sqp_iterations` = 1).
With `thrust_floor_restart` a shifted plan stuck at the thrust floor while the vehicle is slower
than asked is costed against two restarts at full thrust first (three rollouts without
sensitivities, `mpc_rollout`), and the cheapest is the tick's start.
"""

from __future__ import annotations

import math

import numpy as np

from firmware_protocol.state import EAST, POSE, SURGE, YAW
from station.model.dynamics import NU, NW, NX
from station.params.vehicle import VehicleParams
from station.problems import ocp
from station.problems.backends.condensed import mhe_trajectory, mpc_rollout, mpc_trajectory
from station.problems.backends.shooting import box_qp
from station.problems.backends.soft import mpc_soft_solver, soft_cost_params
from station.problems.backends.types import MheSolution, MheWindow, MpcSolution, stage_winds
from station.problems.ocp import BOUNDED_STATES, MheSettings, MpcSettings

_BOUND_TOL = 1e-9
_CONVERGED_STEP = 1e-9
_BACKTRACKS = 30
_PENALTY_ROUNDS = 10


def _violates_bounds(x: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> bool:
    """x (n, 12): does any of x_1..x_n leave the state bounds?"""
    sel = x[1:, BOUNDED_STATES]
    return bool(np.any(sel < lb - _BOUND_TOL) or np.any(sel > ub + _BOUND_TOL))


def _finite(*arrays: np.ndarray) -> bool:
    return all(bool(np.isfinite(a).all()) for a in arrays)


class FastMpc:
    def __init__(self, params: VehicleParams, settings: MpcSettings):
        self.settings = settings
        m = settings.horizon
        step = ocp.discrete_step(
            params, settings.dt_s, settings.rk4_substeps, saturate=settings.saturate_aero
        )
        self.soft = mpc_soft_solver(params, settings, step)
        lo, hi = (np.array(b) for b in params.input_bounds_si())
        self.u_lo, self.u_hi = lo, hi
        self.lb, self.ub = ocp.state_bounds(params)
        self.penalty = settings.solver.soft_bound_l2
        self.q = ocp.mpc_state_weights(settings)
        self.r = ocp.mpc_reference(settings)
        self.rate = np.tile(ocp.input_rate_weights_si(settings, params), m)
        # The cost on u itself (thrust reference, trim inputs): Σ w (u − u_ref)² per stage.
        w_u, u_ref = ocp.mpc_input_weights(settings, params)
        self.thrust = np.tile(w_u, m)
        self.u_ref = np.tile(u_ref, m)
        self.diff = np.eye(NU * m) - np.eye(NU * m, k=-NU)
        self.h_inputs = 2.0 * (
            self.diff.T @ (self.rate[:, None] * self.diff) + np.diag(self.thrust)
        )
        # Stages x_1..x_{M−1} carry the diagonal Qx, x_M the terminal weight P (full matrix).
        self.p_term, self.r_term = ocp.mpc_terminal_weight(settings, params)
        q_all = np.concatenate([np.tile(self.q, m - 1), np.zeros(NX)])
        self._rows = np.flatnonzero(q_all)  # unweighted states do not enter H or f
        self._q_rows = q_all[self._rows]
        self._term = np.flatnonzero(np.any(self.p_term != 0.0, axis=0))
        self._p_term_rows = self.p_term[np.ix_(self._term, self._term)]
        self._term_rows = (m - 1) * NX + self._term
        self.trajectory = mpc_trajectory(step, m, use_codegen=settings.solver.codegen)
        # Objective "track": the line-of-sight term of x_1..x_M (ocp.line_of_sight_terms), its
        # weight, and (c, t) of the solve under way (set from the first rollout of the guess).
        self._los = settings.objective == "track"
        self._los_w = np.full(m, settings.track_heading_weight)
        self._los_w[-1] *= settings.terminal_scale
        self._los_ct: tuple[np.ndarray, np.ndarray] | None = None
        self._u: np.ndarray | None = None
        self._active: np.ndarray | None = None
        # thrust_floor_restart (None: off) needs the arm vehicle's inputs: row 0 its one
        # thrust, row 2 δy.
        restart = settings.thrust_floor_restart and params.arm is not None
        self.rollout = (
            mpc_rollout(step, m, use_codegen=settings.solver.codegen) if restart else None
        )
        self.restart_checks = 0  # ticks whose warm start was stuck at the floor, costed
        self.restarts = 0  # of them, those restarted

    def reset(self) -> None:
        self._u = None
        self._active = None

    @property
    def _guess(self) -> np.ndarray:
        """The input guess U (3, M) of the solve under way (`solve` sets it before its steps)."""
        if self._u is None:
            raise RuntimeError("FastMpc: the input guess is read outside solve()")
        return self._u

    @np.errstate(over="ignore", invalid="ignore")  # non-finite results are checked by the caller
    def qp(self, x0, u, winds, u_prev, refs=None):
        """X̄, H, f, G of the Gauss-Newton QP in δU around the guess U (`refs`: `_references`)."""
        r_stage, r_term = refs or (self.r[:, None], self.r_term)
        xs, g = self.trajectory(x0, u, winds)
        gq = g[self._rows]
        dev = (xs[:, 1:] - r_stage).T.ravel()[self._rows]
        u_flat = u.T.ravel()
        shift = np.zeros_like(u_flat)
        shift[:NU] = u_prev
        g_term = g[self._term_rows]
        dev_term = xs[self._term, -1] - r_term[self._term]
        p_g = self._p_term_rows @ g_term
        h = 2.0 * (gq.T @ (self._q_rows[:, None] * gq) + g_term.T @ p_g) + self.h_inputs
        f = 2.0 * (gq.T @ (self._q_rows * dev) + p_g.T @ dev_term)
        f += 2.0 * (self.diff.T @ (self.rate * (self.diff @ u_flat - shift)))
        f += 2.0 * self.thrust * (u_flat - self.u_ref)
        if self._los:
            if self._los_ct is None:
                self._los_ct = ocp.line_of_sight_terms(self.settings, r_stage[YAW], xs[EAST, 1:])
            coef, _ = self._los_ct
            g3 = g.reshape(self.settings.horizon, NX, -1)
            gz = g3[:, YAW, :] + coef[:, None] * g3[:, EAST, :]
            z = self._line_of_sight_error(xs)
            h += 2.0 * gz.T @ (self._los_w[:, None] * gz)
            f += 2.0 * gz.T @ (self._los_w * z)
        return xs, h, f, g

    def _references(self, winds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(r (12, M) of x_1..x_M, r_term (12,)) for the stage winds (3, M)."""
        if self.settings.objective != "track":
            return self.r[:, None], self.r_term
        refs = ocp.mpc_stage_references(self.settings, winds.T).T
        r_term = self.r_term.copy()
        r_term[[YAW, SURGE]] = refs[[YAW, SURGE], -1]
        return refs, r_term

    def solve(
        self, x0: np.ndarray, wind: np.ndarray, u_prev: np.ndarray, iterations: int | None = None
    ) -> MpcSolution:
        """`wind`: (3,) held over the horizon, or (M, 3), the wind of each stage."""
        m = self.settings.horizon
        solver = self.settings.solver
        n_iter = iterations or solver.sqp_iterations
        if self._u is None:
            self._u = np.tile(np.clip(u_prev, self.u_lo, self.u_hi)[:, None], (1, m))
            n_iter = max(n_iter, solver.cold_start_iterations)
        else:
            self._u = np.concatenate([self._u[:, 1:], self._u[:, -1:]], axis=1)
        winds = stage_winds(wind, m)
        refs = self._references(winds)
        self._los_ct = None
        restarted = False
        if self.rollout is not None and self._stuck_at_floor(x0, refs):
            restarted = self._restart_if_cheaper(x0, winds, u_prev, refs)
        total_iters, ok, status, x_pred = 0, True, "ok", None
        for _ in range(n_iter):
            xs, h, f, g = self.qp(x0, self._u, winds, u_prev, refs)
            xs = xs.copy()  # the buffer is reused by the line search's evaluations
            if not _finite(xs, h, f, g):
                ok, status = False, "non-finite model evaluation"
                break
            u_new, x_pred, iters, ok, status = self._qp_step(xs, h, f, g, x0, winds, u_prev)
            total_iters += iters
            if not ok:
                break
            if n_iter > 1:
                # Iterating to convergence (not the real-time iteration): globalise the full
                # Gauss-Newton step by backtracking on the true cost, as a line-search SQP.
                u_new, x_pred = self._line_search(xs, x0, winds, u_prev, u_new, x_pred, refs)
            change = float(np.max(np.abs(u_new - self._u)))
            self._u = u_new
            if change < _CONVERGED_STEP:
                break
        if not ok or x_pred is None:
            self.reset()
            return MpcSolution(np.zeros((m, NU)), np.zeros((m + 1, NX)), total_iters, False, status)
        if restarted:
            status = f"{status} (restarted at full thrust)"
        return MpcSolution(self._guess.T.copy(), x_pred.T.copy(), total_iters, True, status)

    def _stuck_at_floor(self, x0: np.ndarray, refs) -> bool:
        """Is the warm start's first thrust at its floor while the vehicle is slower than the
        first stage asks? (Faster than asked, the floor is what the cost wants.)"""
        at_floor = self._guess[0, 0] <= self.u_lo[0] + _BOUND_TOL
        return bool(at_floor and x0[SURGE] < refs[0][SURGE, 0])

    def _restart_if_cheaper(self, x0, winds, u_prev, refs) -> bool:
        """Replace the warm start U by a restart if one costs less (`thrust_floor_restart`).

        Two candidates: U at full thrust, and U at full thrust with the lateral mass mirrored
        across the centre line. Why: the way the lateral mass turns the nose changes sign with
        the thrust (in the model: at the floor δy < 0 turns it to +ψ, at full thrust δy > 0
        does), so the plan has two local minima, and a warm start in the slow one stays there
        while the vehicle sinks (docs/experiments.md, Track holding).
        """
        if self.rollout is None:
            raise RuntimeError("FastMpc: thrust_floor_restart is off")
        self.restart_checks += 1
        u = self._guess
        xs = self.rollout(x0, u, winds)[0].copy()
        self._los_ct = ocp.line_of_sight_terms(self.settings, refs[0][YAW], xs[EAST, 1:])
        best, best_cost = u, self.cost(xs, u, u_prev, refs)
        for mirror in (False, True):
            trial = u.copy()
            trial[0] = self.u_hi[0]
            if mirror:
                trial[2] = -trial[2]
            cost = self.cost(self.rollout(x0, trial, winds)[0], trial, u_prev, refs)
            if cost < best_cost:
                best, best_cost = trial, cost
        self._los_ct = None
        if best is u:
            return False
        self._u, self._active = best, None
        self.restarts += 1
        return True

    def cost(self, xs: np.ndarray, u: np.ndarray, u_prev: np.ndarray, refs=None) -> float:
        """The MPC cost of a trajectory (without the constant term of x_0)."""
        r_stage, r_term = refs or (self.r[:, None], self.r_term)
        dev = xs[:, 1:-1] - r_stage[:, : xs.shape[1] - 2]
        dev_term = xs[:, -1] - r_term
        rate = np.diff(np.concatenate([u_prev[:, None], u], axis=1), axis=1).T.ravel()
        u_flat = u.T.ravel()
        los = 0.0
        if self._los:
            los = float(np.sum(self._los_w * self._line_of_sight_error(xs) ** 2))
        return los + float(
            np.sum(self.q[:, None] * dev**2)
            + dev_term @ self.p_term @ dev_term
            + np.sum(self.rate * rate**2)
            + np.sum(self.thrust * (u_flat - self.u_ref) ** 2)
        )

    def _line_of_sight_error(self, xs: np.ndarray) -> np.ndarray:
        """ψ + c·p_y − t of x_1..x_M (the solve's `_los_ct`)."""
        if self._los_ct is None:
            raise RuntimeError("FastMpc: the line-of-sight terms are read outside solve()")
        coef, target = self._los_ct
        return xs[YAW, 1:] + coef * xs[EAST, 1:] - target

    def _line_search(self, xs, x0, winds, u_prev, u_new, x_pred, refs):
        u = self._guess
        current = self.cost(xs, u, u_prev, refs)
        step = u_new - u
        t = 1.0
        for _ in range(_BACKTRACKS):
            trial = u + t * step
            xs_t = self.trajectory(x0, trial, winds)[0].copy()
            if self.cost(xs_t, trial, u_prev, refs) <= current:
                return trial, xs_t
            t *= 0.5
        return u.copy(), xs

    def _qp_step(self, xs, h, f, g, x0, winds, u_prev):
        """One Gauss-Newton step around (xs, U): returns (U_new, X_pred, iterations, ok, status)."""
        m = self.settings.horizon
        u_flat = self._guess.T.ravel()
        lo = np.tile(self.u_lo, m) - u_flat
        hi = np.tile(self.u_hi, m) - u_flat
        res = box_qp(h, f, lo, hi, self._active)
        if not res.converged or not _finite(res.x):
            return None, None, res.iterations, False, "box QP did not converge"
        self._active = res.active
        x_lin = xs.copy()
        x_lin[:, 1:] += (g @ res.x).reshape(m, NX).T
        u_new = (u_flat + res.x).reshape(m, NU).T
        if not _violates_bounds(x_lin.T, self.lb, self.ub):
            return u_new, x_lin, res.iterations, True, "ok"
        penalised = self._penalised_step(xs, h, f, g, lo, hi, res)
        if penalised is not None:
            delta, x_lin, iters = penalised
            u_new = (u_flat + delta).reshape(m, NU).T
            return u_new, x_lin, res.iterations + iters, True, "ok (state bound softened)"
        return self._soft_step(xs, x0, winds, u_prev, res.iterations)

    def _penalised_step(self, xs, h, f, g, lo, hi, res):
        """The step with the violated state bounds as quadratic penalties (soft bounds).

        Semismooth Newton on ρ Σ max(0, violation)², each round a warm-started box QP, until
        the set of violated rows stops changing; None if it does not settle (then the
        multiple-shooting soft QP decides).
        """
        m = self.settings.horizon
        cols = np.array(BOUNDED_STATES)
        g3 = g.reshape(m, NX, NU * m)[:, cols, :]  # rows of x_1..x_M
        base = xs[cols, 1:].T
        x_lin, active, iters = None, None, 0
        delta = res.x
        for _ in range(_PENALTY_ROUNDS):
            sel = base + (g3 @ delta)
            upper, lower = sel > self.ub, sel < self.lb
            now = np.concatenate([upper.ravel(), lower.ravel()])
            if active is not None and np.array_equal(now, active):
                x_lin = xs.copy()
                x_lin[:, 1:] += (g @ delta).reshape(m, NX).T
                return delta, x_lin, iters
            active = now
            c = np.vstack([g3[upper], g3[lower]])
            d = np.concatenate([(base - self.ub)[upper], (base - self.lb)[lower]])
            step = box_qp(
                h + 2.0 * self.penalty * c.T @ c, f + 2.0 * self.penalty * c.T @ d, lo, hi,
                self._active,
            )  # fmt: skip
            iters += step.iterations
            if not step.converged:
                return None
            delta = step.x
        return None

    def _soft_step(self, xs, x0, winds, u_prev, iters):
        u = self._guess
        z = np.vstack([xs, np.concatenate([u_prev[:, None], u], axis=1)])
        z_fix = np.concatenate([x0, u_prev])
        params = soft_cost_params(self.settings, winds, self._los_ct)
        r = self.soft.step(z, u, winds, params, z_fix)
        status = "ok (state bound softened)" if r.success else f"soft QP failed: {r.status}"
        return r.u, r.z[:NX], iters + r.qp_iterations, r.success, status


class FastMhe:
    def __init__(self, params: VehicleParams, settings: MheSettings):
        self.settings = settings
        n = settings.horizon
        step = ocp.discrete_step(
            params, settings.dt_s, settings.rk4_substeps, saturate=settings.saturate_aero
        )
        self.penalty = settings.solver.soft_bound_l2
        self.pu = ocp.mhe_pose_weights(settings)
        self.lb, self.ub = ocp.mhe_state_bounds(params, settings)
        self.prior_w = np.r_[
            [settings.arrival_state_weight] * NX, [settings.wind_prior_weight] * NW
        ]
        self.trajectory = mhe_trajectory(step, n, use_codegen=settings.solver.codegen)

    def reset(self) -> None:
        """Stateless between ticks: the window's priors carry everything."""

    @np.errstate(over="ignore", invalid="ignore")  # non-finite results are checked by the caller
    def qp(self, theta: np.ndarray, window: MheWindow):
        """X̄, H, g, S of the Gauss-Newton step in θ (H, g: half the Hessian and gradient)."""
        n = self.settings.horizon
        xs, s = self.trajectory(theta, window.inputs.T)
        s_pose = s.reshape(n + 1, NX, NX + NW)[1:, POSE, :]
        resid = xs[POSE, 1:].T - window.poses
        w = window.weights[:, None] * self.pu
        h = np.einsum("ki,kij,kil->jl", w, s_pose, s_pose) + np.diag(self.prior_w)
        g = np.einsum("ki,kij,ki->j", w, s_pose, resid)
        g += self.prior_w * (theta - np.concatenate([window.x_prior, window.wind_prior]))
        return xs, h, g, s

    def solve(self, window: MheWindow, iterations: int | None = None) -> MheSolution:
        n = self.settings.horizon
        theta = np.concatenate([window.x_prior, window.wind_prior])
        solver = self.settings.solver
        n_iter = iterations or solver.sqp_iterations
        if window.restart:
            n_iter = max(n_iter, solver.cold_start_iterations)
        ok, status, x_lin, done = True, "ok", None, 0
        for _ in range(n_iter):
            done += 1
            xs, h, grad, s = self.qp(theta, window)
            if not _finite(xs, h, grad, s):
                ok, status = False, "non-finite model evaluation"
                break
            delta = np.linalg.solve(h, -grad)
            if not _finite(delta):
                ok, status = False, "non-finite step"
                break
            x_lin = xs + (s @ delta).reshape(n + 1, NX).T
            if _violates_bounds(x_lin.T, self.lb, self.ub):
                delta, x_lin, status = self._penalised_step(xs, h, grad, s, delta, x_lin)
            # Backtrack on the true cost, in the real-time iteration too: near zero airspeed
            # the linearisation is poor and a full step can throw the estimate (and through
            # the arrival prior every later one) far off; a descent step costs one rollout.
            delta, x_lin = self._line_search(theta, delta, window, xs.copy(), x_lin)
            theta = theta + delta
            if float(np.max(np.abs(delta))) < _CONVERGED_STEP:
                break
        if not ok or x_lin is None:
            return MheSolution(np.zeros((n + 1, NX)), np.zeros(NW), done, False, status)
        return MheSolution(x_lin.T.copy(), theta[NX:].copy(), done, True, status)

    def cost(self, theta: np.ndarray, xs: np.ndarray, window: MheWindow) -> float:
        """The MHE cost; +inf where a trial step's rollout diverged. The line search tries
        steps that can throw the trajectory far enough to overflow (a vehicle tumbling in a side
        wind at the release): such a step is rejected either way, and numpy's overflow warning
        for it told an operator nothing."""
        st = self.settings
        with np.errstate(over="ignore", invalid="ignore"):
            resid = xs[POSE, 1:].T - window.poses
            value = float(
                st.arrival_state_weight * np.sum((theta[:NX] - window.x_prior) ** 2)
                + st.wind_prior_weight * np.sum((theta[NX:] - window.wind_prior) ** 2)
                + np.sum(window.weights[:, None] * self.pu * resid**2)
            )
        return value if math.isfinite(value) else math.inf

    def _line_search(self, theta, delta, window, xs, x_lin):
        """The longest step 2⁻ⁱ·δ that does not raise the cost, and the trajectory it gives."""
        current = self.cost(theta, xs, window)
        t = 1.0
        for _ in range(_BACKTRACKS):
            trial = theta + t * delta
            xs_t = self.trajectory(trial, window.inputs.T)[0].copy()
            if self.cost(trial, xs_t, window) <= current:
                return t * delta, xs_t
            t *= 0.5
        return 0.0 * delta, xs

    def _penalised_step(self, xs, h, grad, s, delta, x_lin):
        """The step with the violated state bounds as quadratic penalties (soft bounds).

        Semismooth Newton on ½ρ Σ max(0, violation)²: re-solve with the rows that the current
        step violates until that set stops changing (15 unknowns: each solve is tiny).
        """
        n = self.settings.horizon
        cols = np.array(BOUNDED_STATES)
        s3 = s.reshape(n + 1, NX, NX + NW)[1:, cols, :]  # (n, 6, 15) rows of x_1..x_n
        active = None
        for _ in range(_PENALTY_ROUNDS):
            sel = x_lin[cols, 1:].T  # (n, 6)
            upper, lower = sel > self.ub, sel < self.lb
            now = np.concatenate([upper.ravel(), lower.ravel()])
            if active is not None and np.array_equal(now, active):
                break
            active = now
            rows_u, rows_l = s3[upper], s3[lower]
            base_u = (xs[cols, 1:].T - self.ub)[upper]
            base_l = (xs[cols, 1:].T - self.lb)[lower]
            c = np.vstack([rows_u, rows_l])
            d = np.concatenate([base_u, base_l])
            h_pen = h + self.penalty * c.T @ c
            g_pen = grad + self.penalty * c.T @ d
            delta = np.linalg.solve(h_pen, -g_pen)
            x_lin = xs + (s @ delta).reshape(n + 1, NX).T
        return delta, x_lin, "ok (state bound softened)"
