"""The moving-horizon estimator of state and wind (paper §IV), in the shared lifecycle.

`Mhe.step(pose, u_applied, t_s)` takes the mocap pose of now and the command applied since the
last tick, and returns x̂ now and v̂_w (constant over the window). The window bookkeeping is
here, common to both back ends (fast real-time iteration, do-mpc reference); see
`station.problems.ocp` for the problem and its units.

Start-up: until N poses have arrived, the window's earlier slots carry measurement weight 0 (only
the dynamics and the arrival cost shape them); the first prior is the first pose at rest with the
configured initial wind. Until the window is full (N ticks since the start or a restart) the
estimate says `wind_ready=False`: its wind is then still mostly the prior (at 0.5 s into a 0.7 m/s
side wind the estimate was 0.33 m/s, at 0.6 s 0.71 m/s). A non-finite pose is a dropout: its slot
gets weight 0, the window still advances. So is a pose that jumps more than `pose_gate_m` /
`pose_gate_rad` from the last accepted one (a mocap glitch); after more than N rejected poses in a
row the estimator restarts from the new pose (the body really is there). A failed solve (or an
exception from the back end) returns the previous estimate propagated one sample through the model,
with success=False and the reason.
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np

from firmware_protocol.state import EULER, P_NED
from station.common.lifecycle import SolveStats, StateEstimate
from station.model.dynamics import NU, NW, NX, POSE_SIZE
from station.params.vehicle import VehicleParams
from station.problems import ocp
from station.problems.backends.types import MheBackend, MheSolution, MheWindow
from station.problems.ocp import MheSettings


class Mhe:
    def __init__(self, params: VehicleParams, settings: MheSettings | None = None):
        self.params = params
        self.settings = settings or MheSettings()
        self.backend: MheBackend | None = None
        st = self.settings
        self._step_fn = ocp.discrete_step(
            params, st.dt_s, st.rk4_substeps, saturate=st.saturate_aero
        )
        self.reset()

    def setup(self) -> None:
        """Build (or load the compiled) solver. Safe to call more than once."""
        if self.backend is not None:
            return
        if self.settings.solver.backend == "dompc":
            from station.problems.backends.dompc import DompcMhe

            self.backend = DompcMhe(self.params, self.settings)
        else:
            from station.problems.backends.fast import FastMhe

            self.backend = FastMhe(self.params, self.settings)

    def reset(self) -> None:
        n = self.settings.horizon
        self._poses: deque[np.ndarray] = deque(maxlen=n)
        self._inputs: deque[np.ndarray] = deque(maxlen=n)
        self._measured: deque[bool] = deque(maxlen=n)
        self._x_prior: np.ndarray | None = None
        self._w_prior = np.array(self.settings.initial_wind_ned_mps, dtype=float)
        self._x_hat: np.ndarray | None = None
        self._last_u = np.zeros(NU)
        self._restart = True
        self._last_pose: np.ndarray | None = None
        self._rejected = 0
        if self.backend is not None:
            self.backend.reset()

    def step(self, pose: np.ndarray, u_applied: np.ndarray, t_s: float) -> StateEstimate:
        start = time.perf_counter()
        pose = np.asarray(pose, dtype=float).ravel()
        u = np.asarray(u_applied, dtype=float).ravel()
        notes = []
        if u.shape != (NU,) or not np.all(np.isfinite(u)):
            notes.append("non-finite input (held the last one)")
            u = self._last_u.copy()
        self._last_u = u
        measured = pose.shape == (POSE_SIZE,) and bool(np.all(np.isfinite(pose)))
        if not measured:
            notes.append("no measurement (non-finite pose)")
        elif self._is_outlier(pose):
            self._rejected += 1
            if self._rejected > self.settings.horizon:
                self.reset()
                notes.append("restarted on a pose far from the estimate")
            else:
                measured = False
                notes.append("pose rejected (jump from the last accepted pose)")
        if measured:
            self._rejected = 0
            self._last_pose = pose
        if self._x_prior is None:
            if not measured:
                return self._result(np.zeros(NX), start, 0, False, "; ".join(notes))
            self._x_prior = ocp.initial_state_from_pose(pose)
        self._poses.append(pose if measured else self._poses_fill())
        self._inputs.append(u)
        self._measured.append(measured)
        window = self._window(self._x_prior)
        sol: MheSolution | None
        try:
            if self.backend is None:
                raise RuntimeError("Mhe.setup() was not called")
            sol = self.backend.solve(window)
            ok, status, iterations = sol.success, sol.status, sol.iterations
            finite = bool(np.all(np.isfinite(sol.x)) and np.all(np.isfinite(sol.wind_ned_mps)))
            ok = ok and finite
        except Exception as exc:  # a solver must never raise into the loop
            ok, status, iterations, sol = False, f"solver error: {exc}", 0, None
        if ok and sol is not None:  # ok only with a solution
            self._x_prior = sol.x[1].copy()
            self._w_prior = sol.wind_ned_mps.copy()
            x_hat = sol.x[-1].copy()
            self._restart = False
        else:
            self._x_prior = self._predict(self._x_prior, window.inputs[0])
            base = self._x_hat if self._x_hat is not None else window.x_prior
            x_hat = self._predict(base, u)
            self._restart = True
            if self.backend is not None:
                self.backend.reset()
            notes.append(status if status != "ok" else "solve failed")
        self._x_hat = x_hat
        if ok and notes:
            ok = False
        text = "; ".join(notes) if notes else status
        return self._result(x_hat, start, iterations, ok, text)

    # -- helpers -----------------------------------------------------------------------------
    def _is_outlier(self, pose: np.ndarray) -> bool:
        if self._last_pose is None:
            return False
        jump = np.abs(pose - self._last_pose)
        return bool(
            jump[P_NED].max() > self.settings.pose_gate_m
            or jump[EULER].max() > self.settings.pose_gate_rad
        )

    def _poses_fill(self) -> np.ndarray:
        return self._poses[-1].copy() if self._poses else np.zeros(POSE_SIZE)

    def _window(self, x_prior: np.ndarray) -> MheWindow:
        n = self.settings.horizon
        missing = n - len(self._poses)
        poses = np.array([self._poses[0]] * missing + list(self._poses))
        inputs = np.array([self._inputs[0]] * missing + list(self._inputs))
        weights = np.array([0.0] * missing + [1.0 if m else 0.0 for m in self._measured])
        return MheWindow(
            x_prior=x_prior.copy(),
            wind_prior=self._w_prior.copy(),
            poses=poses,
            inputs=inputs,
            weights=weights,
            restart=self._restart,
        )

    def _predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x_next = np.asarray(self._step_fn(x, u, self._w_prior)).ravel()
        return x_next if np.all(np.isfinite(x_next)) else x.copy()

    def _result(
        self, x: np.ndarray, start: float, iterations: int, ok: bool, status: str
    ) -> StateEstimate:
        elapsed_ms = (time.perf_counter() - start) * 1e3
        stats = SolveStats(elapsed_ms, iterations, status if status else "ok", ok)
        wind = self._w_prior if np.all(np.isfinite(self._w_prior)) else np.zeros(NW)
        ready = len(self._poses) == self.settings.horizon
        return StateEstimate(np.array(x, dtype=float), wind.copy(), stats, wind_ready=ready)
