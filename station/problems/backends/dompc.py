"""The reference back ends: the paper's toolchain, do-mpc with IPOPT, on the same problems.

The model is do-mpc's "discrete" type with the same RK4 step as the fast back end (so both
solve the same NLP, not two discretisations of it); costs, weights and bounds come from
`station.problems.ocp`. State bounds are hard here, as in the paper (the fast back end softens them
with an exact penalty, which gives the same solution whenever the bounds can be met).

do-mpc 5.1.2 notes (MODEL.md): the MHE needs a y-function (we pass our own window), the wind is
an estimated parameter whose new value is `mhe.p_est0` after `make_step`; the applied inputs are
measurements without noise (a hard equality in do-mpc), the pose is measured with noise weighted
by Pu times the slot's weight (a time-varying parameter, 0 before the first measurement).
`casadi.GlobalOptions.setNumpyMode(1)` breaks do-mpc: never set it.
"""

from __future__ import annotations

import contextlib
import io
import warnings

import casadi as ca
import numpy as np

from firmware_protocol.state import POSE, SURGE, YAW
from station.model.dynamics import NU, NW, NX
from station.params.vehicle import VehicleParams
from station.problems import ocp
from station.problems.backends.types import MheSolution, MheWindow, MpcSolution, stage_winds
from station.problems.ocp import BOUNDED_STATES, MheSettings, MpcSettings, SolverSettings


def _import_do_mpc():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import do_mpc
    return do_mpc


def _ipopt_options(s: SolverSettings) -> dict:
    return {
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "print_time": 0,
        "ipopt.max_iter": s.ipopt_max_iter,
        "ipopt.tol": s.ipopt_tol,
    }


def _state_bound_vectors(
    params: VehicleParams, mhe: MheSettings | None = None
) -> tuple[np.ndarray, np.ndarray]:
    lb, ub = np.full(NX, -np.inf), np.full(NX, np.inf)
    lo, hi = ocp.state_bounds(params) if mhe is None else ocp.mhe_state_bounds(params, mhe)
    lb[list(BOUNDED_STATES)], ub[list(BOUNDED_STATES)] = lo, hi
    return lb, ub


@contextlib.contextmanager
def _quiet():
    """do-mpc prints, and calls numpy on casadi values (a casadi FutureWarning): keep it quiet."""
    with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
        warnings.simplefilter("ignore", FutureWarning)
        yield


def _vec(value) -> np.ndarray:
    """A do-mpc value (DM, struct entry or struct) as a flat float array."""
    if hasattr(value, "cat"):
        value = value.cat
    return np.array(ca.DM(value).full(), dtype=float).ravel()


def _stats(solver_stats: dict) -> tuple[bool, str, int]:
    ok = bool(solver_stats.get("success", False))
    status = "ok" if ok else str(solver_stats.get("return_status", "failed"))
    return ok, status, int(solver_stats.get("iter_count", 0))


class DompcMpc:
    def __init__(self, params: VehicleParams, settings: MpcSettings):
        do_mpc = _import_do_mpc()
        self.settings = settings
        step = ocp.discrete_step(
            params, settings.dt_s, settings.rk4_substeps, saturate=settings.saturate_aero
        )
        model = do_mpc.model.Model("discrete", "SX")
        x = model.set_variable("_x", "x", (NX, 1))
        u = model.set_variable("_u", "u", (NU, 1))
        wind = model.set_variable("_tvp", "wind", (NW, 1))
        # (t, v_x, c) of objective "track" (ocp.line_of_sight_cost; unsaturated here).
        track_ref = model.set_variable("_tvp", "track_ref", (3, 1))
        model.set_rhs("x", step(x, u, wind))
        model.setup()
        mpc = do_mpc.controller.MPC(model)
        mpc.settings.n_horizon = settings.horizon
        mpc.settings.t_step = settings.dt_s
        mpc.settings.store_full_solution = False
        mpc.settings.nlpsol_opts = _ipopt_options(settings.solver)
        track = track_ref if settings.objective == "track" else None
        lterm = ocp.mpc_state_cost(x, settings, track) + ocp.mpc_input_cost(u, settings, params)
        mterm = ocp.mpc_terminal_cost(x, settings, params, track)
        mpc.set_objective(mterm=mterm, lterm=lterm)
        mpc.set_rterm(u=ocp.input_rate_weights_si(settings, params))
        lb, ub = _state_bound_vectors(params)
        mpc.bounds["lower", "_x", "x"] = lb
        mpc.bounds["upper", "_x", "x"] = ub
        u_lo, u_hi = params.input_bounds_si()
        mpc.bounds["lower", "_u", "u"] = np.array(u_lo)
        mpc.bounds["upper", "_u", "u"] = np.array(u_hi)
        self._winds = np.zeros((settings.horizon, NW))
        template = mpc.get_tvp_template()

        def tvp_fun(_t: float):
            # Stage k's wind leads x_k to x_{k+1}; its crab is the reference of x_{k+1} (the
            # cost of x_k, k ≥ 1, and x_M's terminal cost take the previous stage's).
            refs = ocp.mpc_stage_references(settings, self._winds)
            refs = np.column_stack(
                [refs[:, YAW], refs[:, SURGE], np.full(len(refs), 1.0 / settings.track_lookahead_m)]
            )
            for k in range(settings.horizon + 1):
                template["_tvp", k, "wind"] = self._winds[min(k, settings.horizon - 1)]
                template["_tvp", k, "track_ref"] = refs[max(k - 1, 0)]
            return template

        mpc.set_tvp_fun(tvp_fun)
        with _quiet():
            mpc.setup()
        self.mpc = mpc
        self._fresh = True

    def reset(self) -> None:
        self._fresh = True

    def solve(
        self, x0: np.ndarray, wind: np.ndarray, u_prev: np.ndarray, iterations: int | None = None
    ) -> MpcSolution:
        m = self.settings.horizon
        mpc = self.mpc
        self._winds = stage_winds(wind, m).T
        mpc.x0 = x0
        mpc.u0 = u_prev
        if self._fresh:
            mpc.set_initial_guess()
            self._fresh = False
        with _quiet():
            u0 = _vec(mpc.make_step(np.asarray(x0, float).reshape(-1, 1)))
        ok, status, iters = _stats(mpc.solver_stats)
        opt = mpc.opt_x_num
        u_plan = np.array([_vec(opt["_u", k, 0]) for k in range(m)])
        x_plan = np.array([_vec(opt["_x", k, 0, -1]) for k in range(m + 1)])
        u_plan[0] = u0
        return MpcSolution(u_plan, x_plan, iters, ok, status)


class DompcMhe:
    def __init__(self, params: VehicleParams, settings: MheSettings):
        do_mpc = _import_do_mpc()
        self.settings = settings
        n = settings.horizon
        step = ocp.discrete_step(
            params, settings.dt_s, settings.rk4_substeps, saturate=settings.saturate_aero
        )
        model = do_mpc.model.Model("discrete", "SX")
        x = model.set_variable("_x", "x", (NX, 1))
        u = model.set_variable("_u", "u", (NU, 1))
        wind = model.set_variable("_p", "wind", (NW, 1))
        weight = model.set_variable("_tvp", "meas_weight", (1, 1))
        model.set_rhs("x", step(x, u, wind))
        model.set_meas("pose", x[POSE], meas_noise=True)
        model.set_meas("u_meas", u, meas_noise=False)
        model.setup()
        mhe = do_mpc.estimator.MHE(model, p_est_list=["wind"])
        mhe.settings.n_horizon = n
        mhe.settings.t_step = settings.dt_s
        mhe.settings.store_full_solution = False
        mhe.settings.meas_from_data = False
        mhe.settings.nlpsol_opts = _ipopt_options(settings.solver)
        p_v = weight * ca.diag(ca.DM(ocp.mhe_pose_weights(settings)))
        mhe.set_default_objective(
            P_x=settings.arrival_state_weight * np.eye(NX),
            P_v=p_v,
            P_p=settings.wind_prior_weight * np.eye(NW),
        )
        lb, ub = _state_bound_vectors(params, settings)
        mhe.bounds["lower", "_x", "x"] = lb
        mhe.bounds["upper", "_x", "x"] = ub
        self._window: MheWindow | None = None
        tvp_template = mhe.get_tvp_template()
        y_template = mhe.get_y_template()

        def tvp_fun(_t: float):
            if self._window is None:  # do-mpc probes the function once at set-up
                return tvp_template
            for k in range(n):
                tvp_template["_tvp", k, "meas_weight"] = self._window.weights[k]
            return tvp_template

        def y_fun(_t: float):
            if self._window is None:
                return y_template
            for k in range(n):
                y_template["y_meas", k] = np.concatenate(
                    [self._window.poses[k], self._window.inputs[k]]
                )
            return y_template

        mhe.set_tvp_fun(tvp_fun)
        mhe.set_y_fun(y_fun)
        with _quiet():
            mhe.setup()
        self.mhe = mhe
        self._fresh = True

    def reset(self) -> None:
        self._fresh = True

    def solve(self, window: MheWindow, iterations: int | None = None) -> MheSolution:
        n = self.settings.horizon
        mhe = self.mhe
        self._window = window
        if self._fresh or window.restart:
            # do-mpc takes the arrival prior from its previous solution's x_1 (the same rule as
            # the window's x_prior); on a (re)start, seed it with the window's priors.
            mhe.x0 = window.x_prior
            mhe.p_est0 = window.wind_prior
            mhe.u0 = window.inputs[0]
            mhe.set_initial_guess()
            self._fresh = False
        y_now = np.concatenate([window.poses[-1], window.inputs[-1]]).reshape(-1, 1)
        with _quiet():
            mhe.make_step(y_now)
        ok, status, iters = _stats(mhe.solver_stats)
        opt = mhe.opt_x_num
        xs = np.array([_vec(opt["_x", k, -1]) for k in range(n + 1)])
        wind = _vec(mhe.p_est0)
        return MheSolution(xs, wind, iters, ok, status)
