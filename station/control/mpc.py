"""The model predictive controller (paper §IV), in the shared lifecycle.

`Mpc.step(estimate, t_s)` returns the first input of the plan for x̂ and the wind v̂_w held over
the horizon. What is solved is in `station.problems.ocp` (costs, weights and their units, bounds);
which back end solves it is `settings.solver.backend`.

x̂ is clipped into the state bounds before the solve (an estimate a hair outside them, e.g. a
slightly negative forward speed at release, would make the hard-bounded reference infeasible).
On a failed solve, an exception in the back end, or a non-finite estimate, the command is the
next input of the last good plan (shifted), or the previous command once the plan is used up;
always finite and within the input bounds, with success=False and the reason in the stats.

Delay compensation (`settings.input_delay_s`, D samples): the actuators lag the command (thrust
and moving mass, τ ≈ 0.1 s), so a command acts about τ later. The plan then starts from x̂
predicted D samples ahead with the last D commands (already sent, still to take effect), and
its first input is the one that will act then. The OCP itself is unchanged (both back ends).

With a wind map (`wind_map`, a `WindField`): the wind of stage k is the map's at the stage's
predicted position p_k plus the MHE's residual r = v̂_w − map(p̂ now) (what the map misses here:
its error, a gust, the fan switched off), faded where the map is confident
(`settings.map_residual_decay_s`). While the estimate's wind is not ready (`wind_ready`: the
MHE's horizon still filling, a controlled take-off's first 0.5 s) the map alone is flown,
ungated (the MHE's prior, zero, would cancel the map at the release, and cannot confirm or
contradict it), and the gate below learns nothing. The predicted path is the previous plan's
positions shifted one sample (the last held); on the first tick, after a failure or a reset,
the straight line at x̂'s ground velocity. Where the map knows nothing (zero wind, zero
confidence) every stage gets v̂_w: the constant-wind MPC.

The map is gated (`settings.map_gate`, station/control/map_gate.py): stage k's wind is
v̂_w + g·(the map's prediction − v̂_w), g in [0, 1] the map's gain, estimated from whether the
MHE's wind has changed along the path as the map said it would. By default g starts at 0 in
each flight (a map earns its trust), so a map of a fan that is off or moved flies as the
constant-wind MPC. The map is queried once a tick, at the 22 points (here, the 20 stages, where
the MHE's wind was met), in one gather where the map offers it (`wind_and_confidence_at`).
"""

from __future__ import annotations

import time
from collections import deque

import casadi as ca
import numpy as np

from firmware_protocol.state import EULER, P_NED, V_BODY
from station.common.lifecycle import ControlOutput, SolveStats, StateEstimate, WindField
from station.control.map_gate import MapGate
from station.model import codegen
from station.model.dynamics import NU, NW, NX, rotation_body_to_ned
from station.params.vehicle import GF_TO_N, VehicleParams
from station.problems import ocp
from station.problems.backends.types import MpcBackend
from station.problems.ocp import MpcSettings


def _query(field: WindField, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A field's wind (n, 3) and confidence (n,) at points (n, 3), in one query where it offers
    one (station/estimation/wind_map.py `wind_and_confidence_at`)."""
    n = len(points)
    both = getattr(field, "wind_and_confidence_at", None)
    if both is not None:
        wind, confidence = both(points)
    else:
        wind, confidence = field.wind_at(points), field.confidence_at(points)
    return (np.asarray(wind, dtype=float).reshape(n, NW),
            np.asarray(confidence, dtype=float).reshape(n))  # fmt: skip


class Mpc:
    def __init__(
        self,
        params: VehicleParams,
        settings: MpcSettings | None = None,
        wind_map: WindField | None = None,
    ):
        self.params = params
        self.settings = settings or MpcSettings()
        self.wind_map = wind_map
        self.backend: MpcBackend | None = None
        lo, hi = (np.array(b, dtype=float) for b in params.input_bounds_si())
        self.u_lo, self.u_hi = lo, hi
        self.x_lo, self.x_hi = ocp.state_bounds(params)
        self.delay_steps = max(0, round(self.settings.input_delay_s / self.settings.dt_s))
        self._predict: codegen.BufferedCall | None = None
        self.gate = MapGate(self.settings.map_gate)
        self.reset()

    def setup(self) -> None:
        """Build (or load the compiled) solver. Safe to call more than once."""
        if self.backend is not None:
            return
        if self.settings.solver.backend == "dompc":
            from station.problems.backends.dompc import DompcMpc

            self.backend = DompcMpc(self.params, self.settings)
        else:
            from station.problems.backends.fast import FastMpc

            self.backend = FastMpc(self.params, self.settings)
        if self.delay_steps:
            st = self.settings
            step = ocp.discrete_step(self.params, st.dt_s, st.rk4_substeps, saturate=False)
            self._predict = codegen.BufferedCall(
                codegen.compiled(step) if st.solver.codegen else step
            )

    def default_command(self) -> np.ndarray:
        """The paper's open-loop command (F = 10 gf, δ = 0), clipped to the bounds."""
        u = np.zeros(NU)
        u[0] = 10.0 * GF_TO_N
        if self.params.gondola is not None:
            u[:2] = 5.0 * GF_TO_N
            u[2] = self.params.gondola.gondola_position_m[0]
        return np.clip(u, self.u_lo, self.u_hi)

    def reset(self, u_prev: np.ndarray | None = None) -> None:
        """Forget the plan; `u_prev` is the command in force (default: `default_command`)."""
        self._u_prev = self.default_command() if u_prev is None else np.asarray(u_prev, float)
        self._plan: np.ndarray | None = None
        self._plan_index = 0
        self._path: np.ndarray | None = None  # the last plan's states (M+1, 12)
        self._path_t_s = 0.0  # when it was planned
        # The commands sent but not yet acting (delay compensation), oldest first.
        self._pending = deque([self._u_prev.copy()] * self.delay_steps, maxlen=self.delay_steps)
        self.gate.reset()
        if self.backend is not None:
            self.backend.reset()

    def step(self, estimate: StateEstimate, t_s: float) -> ControlOutput:
        start = time.perf_counter()
        x = np.asarray(estimate.x, dtype=float).ravel()
        wind = np.asarray(estimate.wind_ned_mps, dtype=float).ravel()
        if (
            x.shape != (NX,)
            or wind.shape != (NW,)
            or not (np.all(np.isfinite(x)) and np.all(np.isfinite(wind)))
        ):
            return self._fallback(start, 0, "non-finite estimate")
        p_here = x[P_NED].copy()
        x = self._predict_ahead(x.copy(), wind)
        bounded = list(ocp.BOUNDED_STATES)
        x[bounded] = np.clip(x[bounded], self.x_lo, self.x_hi)
        backend = self.backend
        if backend is None:
            raise RuntimeError("Mpc.setup() was not called")
        try:
            winds = self._stage_winds(p_here, x, wind, t_s, estimate.wind_ready)
            sol = backend.solve(x, winds, self._u_prev.copy())
        except Exception as exc:  # a solver (or a map) must never raise into the loop
            backend.reset()
            return self._fallback(start, 0, f"solver error: {exc}")
        if not sol.success or not np.all(np.isfinite(sol.u)):
            backend.reset()
            return self._fallback(start, sol.iterations, sol.status or "solve failed")
        u = np.clip(sol.u[0], self.u_lo, self.u_hi)
        self._plan, self._plan_index = np.clip(sol.u, self.u_lo, self.u_hi), 1
        self._u_prev = u
        self._pending.append(u.copy())
        predicted = sol.x if np.all(np.isfinite(sol.x)) else None
        self._path, self._path_t_s = predicted, t_s
        stats = SolveStats(self._elapsed_ms(start), sol.iterations, sol.status, True)
        return ControlOutput(u.copy(), stats, predicted)

    def _stage_winds(
        self,
        p_here: np.ndarray,
        x0: np.ndarray,
        wind: np.ndarray,
        t_s: float,
        wind_ready: bool = True,
    ) -> np.ndarray:
        """The wind of each stage (M, 3) of the plan from x0, or `wind` (3,) without a map;
        `p_here`: the estimated position now, where the residual is taken (none while the
        estimate's wind is not `wind_ready`)."""
        if self.wind_map is None:
            return wind
        st, m = self.settings, self.settings.horizon
        # Stage k starts k samples from now: the last plan's path that far on (interpolated
        # when the plan's sample is not the tick, held past its end).
        shift = (t_s - self._path_t_s) / st.dt_s
        # The points of the one query: here (the residual), the M stages, where the MHE's wind
        # was met (the gate).
        points = np.empty((m + 2, 3))
        points[0] = p_here
        points[1] = x0[P_NED]
        if self._path is not None and len(self._path) == m + 1 and 0.0 < shift < m:
            at = np.minimum(np.arange(1, m) + shift, m)
            i0 = np.minimum(at.astype(int), m - 1)
            a = (at - i0)[:, None]
            old = self._path[:, P_NED]
            points[2 : m + 1] = old[i0] + a * (old[i0 + 1] - old[i0])
        else:
            v_ned = np.array(rotation_body_to_ned(ca.DM(x0[EULER]))) @ x0[V_BODY]
            points[2 : m + 1] = x0[P_NED] + np.arange(1, m)[:, None] * st.dt_s * v_ned
        points[m + 1] = self.gate.lagged_position(t_s, p_here)
        mapped, confidence = _query(self.wind_map, points)
        if not wind_ready:
            # The MHE can neither correct nor contradict the map yet: the map alone.
            winds = mapped[1 : m + 1]
            return winds if np.all(np.isfinite(winds)) else wind
        gain = self.gate.update(t_s, mapped[-1], wind, float(confidence[-1]))
        if gain <= 0.0:
            return wind  # the map unconfirmed: the constant-wind MPC, exactly
        residual = wind - mapped[0]
        predicted = mapped[1 : m + 1] + residual
        if st.map_residual_decay_s > 0:
            faded = 1.0 - np.exp(-np.arange(m) * st.dt_s / st.map_residual_decay_s)
            predicted -= (np.clip(confidence[1 : m + 1], 0.0, 1.0) * faded)[:, None] * residual
        winds = wind + gain * (predicted - wind)
        return winds if np.all(np.isfinite(winds)) else wind

    def _fallback(self, start: float, iterations: int, status: str) -> ControlOutput:
        if self._plan is not None and self._plan_index < len(self._plan):
            u = self._plan[self._plan_index]
            self._plan_index += 1
        else:
            u = self._u_prev
        u = np.clip(np.nan_to_num(u, nan=0.0), self.u_lo, self.u_hi)
        self._path = None
        self._u_prev = u
        self._pending.append(u.copy())
        stats = SolveStats(self._elapsed_ms(start), iterations, status, False)
        return ControlOutput(u.copy(), stats, None)

    def _predict_ahead(self, x: np.ndarray, wind: np.ndarray) -> np.ndarray:
        """x̂ advanced over the delay with the commands still to act (the model, wind held).

        The prediction uses the unsaturated model (as the estimator does); a non-finite result
        (a diverging prediction) falls back to x̂ itself.
        """
        if self._predict is None:
            return x
        x_ahead = x
        for u in self._pending:
            x_ahead = self._predict(x_ahead, u, wind)[0].copy()
        return x_ahead if np.all(np.isfinite(x_ahead)) else x

    @staticmethod
    def _elapsed_ms(start: float) -> float:
        return (time.perf_counter() - start) * 1e3
