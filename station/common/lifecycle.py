"""The one lifecycle every estimator and controller shares (DESIGN.md, example 9).

Build from settings, `setup()` once (build or load compiled solvers), then `step(...)` each tick
with the time passed in. Each step returns its result with `SolveStats`, so the station can swap
MHE-MPC, PID and open loop by configuration and act on solver trouble without exceptions: a failed
or infeasible solve is a status, never an exception into the control loop, never a non-finite
command.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class SolveStats:
    solve_time_ms: float = 0.0
    iterations: int = 0
    status: str = "ok"
    """"ok", or a short reason an operator can read ("max iterations", "infeasible", ...)."""
    success: bool = True


@dataclass(frozen=True)
class StateEstimate:
    """What the estimator tells the controller: x̂ (12, SI, NED) and the wind v̂_w (3, NED, m/s)."""

    x: np.ndarray
    wind_ned_mps: np.ndarray
    stats: SolveStats = field(default_factory=SolveStats)
    wind_ready: bool = True
    """False while the wind is not yet estimated from a full horizon (the MHE's first N ticks
    after a release or restart, when it is still mostly its prior): a controller with another
    source of the wind (a map) should prefer it (station/control/mpc.py)."""


@dataclass(frozen=True)
class ControlOutput:
    """The command u, SI, in `VehicleParams.input_names` order; always finite and within bounds."""

    u: np.ndarray
    stats: SolveStats = field(default_factory=SolveStats)
    predicted_x: np.ndarray | None = None
    """The predicted state trajectory (M+1, 12), for the dashboard; None where not applicable."""


class WindField(Protocol):
    """A map of the arena's wind: what the vehicle will meet where (station/estimation/wind_map.py
    learns one from flights; the MPC of `mhe-mpc-map` predicts with one).

    Steady in time: the map holds the mean wind of a place, the estimator the wind now."""

    def wind_at(self, p_ned_m: np.ndarray) -> np.ndarray:
        """Positions (n, 3) NED m -> the wind there (n, 3) NED m/s; zero where unknown."""
        ...

    def confidence_at(self, p_ned_m: np.ndarray) -> np.ndarray:
        """Positions (n, 3) NED m -> how far to trust `wind_at` there (n,), 0 (unknown) to 1."""
        ...


class Estimator(Protocol):
    def setup(self) -> None: ...

    def step(self, pose: np.ndarray, u_applied: np.ndarray, t_s: float) -> StateEstimate:
        """pose = [p_ned_m (3), euler_rad (3)] from motion capture; u_applied = last command, SI."""
        ...


class Controller(Protocol):
    def setup(self) -> None: ...

    def step(self, estimate: StateEstimate, t_s: float) -> ControlOutput: ...
