"""The optimal-control problems (MHE, MPC, the whole-flight performance bound), their
settings and the solver back ends that solve them."""

from __future__ import annotations

from station.problems.flight_bound import BoundResult, BoundSettings, solve_bound
from station.problems.ocp import (
    MheSettings,
    MpcSettings,
    SolverSettings,
    lqr_mpc_settings,
    paper_mpc_settings,
)

__all__ = [
    "BoundResult",
    "BoundSettings",
    "MheSettings",
    "MpcSettings",
    "SolverSettings",
    "lqr_mpc_settings",
    "paper_mpc_settings",
    "solve_bound",
]
