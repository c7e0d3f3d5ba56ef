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

from station.model.dynamics import NU, NW, NX
from station.params.vehicle import VehicleParams
from station.problems import ocp
from station.problems.backends.rti import RtiSolver, StagedProblem
from station.problems.ocp import MpcSettings


def mpc_soft_solver(params: VehicleParams, settings: MpcSettings, step: ca.Function) -> RtiSolver:
    s, m = settings.solver, settings.horizon
    z, u, w = ca.SX.sym("z", NX + NU), ca.SX.sym("u", NU), ca.SX.sym("w", NW)
    dynamics = ca.Function("mpc_phi", [z, u, w], [ca.vertcat(step(z[:NX], u, w), u)])

    def cost(zs: list[ca.SX], us: list[ca.SX], _p: ca.SX) -> ca.SX:
        total = ocp.mpc_terminal_cost(zs[m][:NX], settings, params)
        for k in range(m):
            total += ocp.mpc_stage_cost(zs[k][:NX], us[k], zs[k][NX:], settings, params)
        return total

    lb, ub = ocp.state_bounds(params)
    u_lo, u_hi = (np.array(b) for b in params.input_bounds_si())
    problem = StagedProblem(
        name=f"mpc_soft_n{m}",
        horizon=m,
        nz=NX + NU,
        nu=NU,
        n_stage_param=NW,
        n_cost_param=1,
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
