"""A simple estimator for the baselines: the mocap pose, with rates from a sliding-window fit.

The PID and the open loop need the full state but not the wind. This estimator takes the pose
[p_ned_m, euler_rad] each tick, fits a straight line to the last `window_samples` poses over their
tick times (a least-squares derivative: for white noise σ its rate noise is
σ·√(12 / (n(n²−1))) / Δt, a fifth of a two-point difference at n = 6, for a lag of (n−1)Δt/2),
and returns x̂ = [pose, v_b = Rᵀ ṗ, ω = J(e)⁻¹ ė] with a zero wind estimate. A non-finite pose
is a dropout (the convention the MHE shares): the last pose is carried forward along the fitted
rates. It implements the Estimator protocol of station/common/lifecycle.py; it has no solver, so its
statistics report zero iterations and only fail before the first measurement.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass

import casadi as ca
import numpy as np

from firmware_protocol.state import EULER, P_NED, STATE_SIZE
from station.common.lifecycle import SolveStats, StateEstimate
from station.model.dynamics import POSE_SIZE, rotation_body_to_ned


@dataclass(frozen=True)
class PoseFilterSettings:
    window_samples: int = 6

    def __post_init__(self) -> None:
        if self.window_samples < 2:
            raise ValueError(f"window_samples must be at least 2, got {self.window_samples}")


class PoseFilterEstimator:
    """Estimator protocol: pose as measured, velocities from a windowed line fit, wind zero."""

    def __init__(self, settings: PoseFilterSettings | None = None):
        self.settings = settings or PoseFilterSettings()
        self._times: deque[float] = deque(maxlen=self.settings.window_samples)
        self._poses: deque[np.ndarray] = deque(maxlen=self.settings.window_samples)

    def setup(self) -> None:
        self._times.clear()
        self._poses.clear()

    def step(self, pose: np.ndarray, u_applied: np.ndarray, t_s: float) -> StateEstimate:
        start = time.perf_counter()  # for the statistics only; control time is t_s
        pose = np.asarray(pose, dtype=float).reshape(-1)
        measured = pose.shape == (POSE_SIZE,) and bool(np.all(np.isfinite(pose)))
        if measured:
            self._times.append(float(t_s))
            self._poses.append(pose.copy())
        elif not self._poses:
            elapsed_ms = (time.perf_counter() - start) * 1e3
            stats = SolveStats(elapsed_ms, 0, "no measurement yet", False)
            return StateEstimate(
                x=np.full(STATE_SIZE, np.nan), wind_ned_mps=np.zeros(3), stats=stats
            )
        rates = np.zeros(POSE_SIZE)
        if len(self._times) >= 2:
            t = np.array(self._times)
            t_mean = t.mean()
            spread = float((t - t_mean) @ (t - t_mean))
            if spread > 0:
                rates = (t - t_mean) @ np.array(self._poses) / spread
        if not measured:
            # A dropout: carry the last pose forward along the fitted rates.
            pose = self._poses[-1] + rates * (float(t_s) - self._times[-1])
        phi, theta, psi = pose[EULER]
        rotation = np.array(rotation_body_to_ned(ca.DM(pose[EULER])))
        v_body = rotation.T @ rates[P_NED]
        # ω from ė = J(e) ω: p = φ̇ − sinθ ψ̇, q = cosφ θ̇ + sinφ cosθ ψ̇, r = −sinφ θ̇ + cosφ cosθ ψ̇.
        d_phi, d_theta, d_psi = rates[EULER]
        omega = np.array(
            [
                d_phi - math.sin(theta) * d_psi,
                math.cos(phi) * d_theta + math.sin(phi) * math.cos(theta) * d_psi,
                -math.sin(phi) * d_theta + math.cos(phi) * math.cos(theta) * d_psi,
            ]
        )
        x = np.concatenate([pose, v_body, omega])
        stats = SolveStats(solve_time_ms=(time.perf_counter() - start) * 1e3)
        return StateEstimate(x=x, wind_ned_mps=np.zeros(3), stats=stats)
