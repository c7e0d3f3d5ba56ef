"""What the MHE and MPC wrappers hand to a back end, what a back end returns, and the back ends'
interface (each solver, do-mpc's or the fast one, is one implementation of it)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from station.model.dynamics import NW


def stage_winds(wind: np.ndarray, horizon: int) -> np.ndarray:
    """(3, M) from a wind (3,) held over the horizon or one per stage (M, 3); ValueError else."""
    w = np.asarray(wind, dtype=float)
    if w.shape == (NW,):
        return np.tile(w[:, None], (1, horizon))
    if w.shape == (horizon, NW):
        return w.T.copy()
    raise ValueError(f"MPC wind: expected ({NW},) or ({horizon}, {NW}), got {w.shape}")


@dataclass(frozen=True)
class MheWindow:
    """One MHE problem: priors, the last N poses (slots 1..N) and the N inputs before them."""

    x_prior: np.ndarray
    """(12,) prior of x_0 (the previous solution's x_1)."""
    wind_prior: np.ndarray
    """(3,) prior of the wind (the previous estimate)."""
    poses: np.ndarray
    """(N, 6) pose of x_1..x_N; rows before the first measurement hold a copy and weight 0."""
    inputs: np.ndarray
    """(N, 3) u_0..u_{N−1}, SI: u_k is applied from x_k to x_{k+1}."""
    weights: np.ndarray
    """(N,) 1 for a measured slot, 0 for a slot before the first measurement."""
    restart: bool = False
    """True on the first problem (no previous solution to shift)."""


@dataclass(frozen=True)
class MheSolution:
    x: np.ndarray
    """(N+1, 12) the estimated window; x[-1] is the estimate now."""
    wind_ned_mps: np.ndarray
    iterations: int
    success: bool
    status: str


@dataclass(frozen=True)
class MpcSolution:
    u: np.ndarray
    """(M, 3) planned inputs, SI; u[0] is the command now."""
    x: np.ndarray
    """(M+1, 12) predicted states."""
    iterations: int
    success: bool
    status: str


class MheBackend(Protocol):
    """An MHE solver (DompcMhe, FastMhe)."""

    def reset(self) -> None:
        """Forget the warm start: the next window is solved from scratch."""
        ...

    def solve(self, window: MheWindow, iterations: int | None = None) -> MheSolution: ...


class MpcBackend(Protocol):
    """An MPC solver (DompcMpc, FastMpc)."""

    def reset(self) -> None:
        """Forget the warm start: the next problem is solved from scratch."""
        ...

    def solve(
        self, x0: np.ndarray, wind: np.ndarray, u_prev: np.ndarray, iterations: int | None = None
    ) -> MpcSolution:
        """`wind`: (3,) NED m/s held over the horizon, or (M, 3), one per stage (`stage_winds`)."""
        ...
