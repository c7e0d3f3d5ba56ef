"""How a flight is graded: the paper's tracking metrics and one closed-loop cost for all of them.

- RMSE of y and ψ over the whole trial (every control tick from release), as the paper reports.
- cRMSE (paper §V): at each control tick the RMSE so far, summed over the ticks; it grows with the
  length of a flight, so compare flights that end the same way.
- The closed-loop cost: the MPC stage cost of MODEL.md evaluated on the TRUE trajectory and the
  commands actually sent, over the controlled phase (from the first controlled tick; its Δu is
  taken against the take-off command), in SI units (m, rad, m/s, rad/s, N):
      Σ_k ‖x_k − x_des‖²_Qx + Σ_k ‖u_k − u_{k−1}‖²_Qu,
  Qx = diag(0, 10, 10; 0, 0, 100; 0, 0, 0; 5, 5, 5), Qu = diag(200, 300, 300),
  x_des: y = 0, p_z = −altitude, ψ = 0, ω = 0. Every controller (open loop, PID, MPC) is graded on
  this same number, whatever its own objective is.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from firmware_protocol.state import DOWN, EAST, NORTH, STATE_SIZE, YAW

STATE_WEIGHTS_SI = np.array([0, 10, 10, 0, 0, 100, 0, 0, 0, 5, 5, 5], dtype=float)
"""diag(Qx), MODEL.md (paper §IV), in SI units."""
INPUT_RATE_WEIGHTS_SI = np.array([200, 300, 300], dtype=float)
"""diag(Qu) on Δu = u_k − u_{k−1}, MODEL.md (paper §IV), SI (N, m)."""


@dataclass(frozen=True)
class FlightMetrics:
    duration_s: float
    final_x_m: float
    final_y_m: float
    rmse_y_m: float
    rmse_psi_deg: float
    crmse_y_m: float
    crmse_psi_deg: float
    max_abs_psi_deg: float
    """Over the controlled phase (after take-off); NaN if there was none."""
    closed_loop_cost: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def _crmse(values: np.ndarray) -> float:
    running = np.sqrt(np.cumsum(values**2) / np.arange(1, len(values) + 1))
    return float(running.sum())


def closed_loop_cost(
    x_true: np.ndarray, u: np.ndarray, controlled: np.ndarray, altitude_m: float
) -> float:
    """The MPC stage cost of MODEL.md on the true trajectory; see the module docstring."""
    idx = np.flatnonzero(controlled)
    if idx.size == 0:
        return 0.0
    x_des = np.zeros(STATE_SIZE)
    x_des[DOWN] = -altitude_m
    dx = x_true[idx] - x_des
    state_cost = float(np.sum(dx**2 * STATE_WEIGHTS_SI))
    first = idx[0]
    u_seq = u[max(first - 1, 0) : idx[-1] + 1]
    du = np.diff(u_seq, axis=0)
    return state_cost + float(np.sum(du**2 * INPUT_RATE_WEIGHTS_SI))


def flight_metrics(
    x_true: np.ndarray, u: np.ndarray, controlled: np.ndarray, altitude_m: float, dt_s: float
) -> FlightMetrics:
    if len(x_true) == 0:  # aborted before the release: nothing was flown
        nan = math.nan
        return FlightMetrics(0.0, nan, nan, nan, nan, nan, nan, nan, 0.0)
    y = x_true[:, EAST]
    psi_deg = np.degrees(x_true[:, YAW])
    psi_controlled = psi_deg[controlled]
    return FlightMetrics(
        duration_s=float(len(y) - 1) * dt_s,
        final_x_m=float(x_true[-1, NORTH]),
        final_y_m=float(y[-1]),
        rmse_y_m=float(np.sqrt(np.mean(y**2))),
        rmse_psi_deg=float(np.sqrt(np.mean(psi_deg**2))),
        crmse_y_m=_crmse(y),
        crmse_psi_deg=_crmse(psi_deg),
        max_abs_psi_deg=float(np.max(np.abs(psi_controlled))) if psi_controlled.size else math.nan,
        closed_loop_cost=closed_loop_cost(x_true, u, controlled, altitude_m),
    )
