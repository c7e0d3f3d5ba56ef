"""The MPC as a `StagedProblem` with soft state bounds: the fast MPC's fallback.

Used when the condensed Gauss-Newton step (without state bounds) would leave a state bound; the
multiple-shooting QP here carries the bounds as soft constraints (L1 + L2 slack penalty) so it is
always feasible. Stage state z = [x, u_{k−1}] keeps the input-rate cost inside a stage. (The
MHE, with 15 unknowns, softens its bounds in the condensed step itself.)

Evaluated in CasADi's virtual machine, not compiled: it runs only on the rare ticks where a bound
would be left, and compiling it would make the first build much longer (docs/experiments.md,
Solver back ends).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from firmware_protocol.state import SURGE, YAW
from station.model.dynamics import NU, NW, NX
from station.params.vehicle import VehicleParams
from station.problems import ocp
from station.problems.backends.rti import RtiSolver, StagedProblem
from station.problems.ocp import MpcSettings


def mpc_soft_solver(params: VehicleParams, settings: MpcSettings, step: ca.Function) -> RtiSolver:
    s, m = settings.solver, settings.horizon
    z, u, w = ca.SX.sym("z", NX + NU), ca.SX.sym("u", NU), ca.SX.sym("w", NW)
    dynamics = ca.Function("mpc_phi", [z, u, w], [ca.vertcat(step(z[:NX], u, w), u)])

    track = settings.objective == "track"

    def cost(zs: list[ca.SX], us: list[ca.SX], p: ca.SX) -> ca.SX:
        # Objective "track": P holds (t, v_x, c) of x_1..x_M (`soft_cost_params`).
        def ref(k: int) -> ca.SX | None:
            j = max(k - 1, 0)
            return p[3 * j : 3 * j + 3] if track else None

        total = ocp.mpc_terminal_cost(zs[m][:NX], settings, params, ref(m))
        for k in range(m):
            total += ocp.mpc_stage_cost(zs[k][:NX], us[k], zs[k][NX:], settings, params, ref(k))
        return total

    lb, ub = ocp.state_bounds(params)
    u_lo, u_hi = (np.array(b) for b in params.input_bounds_si())
    problem = StagedProblem(
        name=f"mpc_soft_n{m}",
        horizon=m,
        nz=NX + NU,
        nu=NU,
        n_stage_param=NW,
        n_cost_param=3 * m if track else 1,
        dynamics=dynamics,
        cost=cost,
        bounded=ocp.BOUNDED_STATES,
        lb=lb,
        ub=ub,
        u_lo=u_lo,
        u_hi=u_hi,
        fix_first_state=True,
        soft_l1=s.soft_bound_l1,
        soft_l2=s.soft_bound_l2,
    )
    return RtiSolver(problem, use_codegen=False, qp_max_iter=s.qp_max_iter)


def soft_cost_params(
    settings: MpcSettings,
    winds: np.ndarray,
    line_of_sight: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """The soft solver's cost parameters for the stage winds (3, M): (t, v_x, c) of x_1..x_M
    for objective "track" (`line_of_sight`: (c, t) of ocp.line_of_sight_terms; None: the
    unsaturated ones), else one unused zero."""
    if settings.objective != "track":
        return np.zeros(1)
    refs = ocp.mpc_stage_references(settings, np.asarray(winds).T)
    psi_c = refs[:, YAW]
    coef, target = line_of_sight or ocp.line_of_sight_terms(settings, psi_c, np.zeros_like(psi_c))
    return np.column_stack([target, refs[:, SURGE], coef]).ravel()
