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
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np

from station.common.lifecycle import ControlOutput, SolveStats, StateEstimate
from station.model import codegen
from station.model.dynamics import NU, NW, NX
from station.params.vehicle import GF_TO_N, VehicleParams
from station.problems import ocp
from station.problems.backends.types import MpcBackend
from station.problems.ocp import MpcSettings


class Mpc:
    def __init__(self, params: VehicleParams, settings: MpcSettings | None = None):
        self.params = params
        self.settings = settings or MpcSettings()
        self.backend: MpcBackend | None = None
        lo, hi = (np.array(b, dtype=float) for b in params.input_bounds_si())
        self.u_lo, self.u_hi = lo, hi
        self.x_lo, self.x_hi = ocp.state_bounds(params)
        self.delay_steps = max(0, round(self.settings.input_delay_s / self.settings.dt_s))
        self._predict: codegen.BufferedCall | None = None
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
        # The commands sent but not yet acting (delay compensation), oldest first.
        self._pending = deque([self._u_prev.copy()] * self.delay_steps, maxlen=self.delay_steps)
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
        x = self._predict_ahead(x.copy(), wind)
        bounded = list(ocp.BOUNDED_STATES)
        x[bounded] = np.clip(x[bounded], self.x_lo, self.x_hi)
        backend = self.backend
        if backend is None:
            raise RuntimeError("Mpc.setup() was not called")
        try:
            sol = backend.solve(x, wind, self._u_prev.copy())
        except Exception as exc:  # a solver must never raise into the loop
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
        stats = SolveStats(self._elapsed_ms(start), sol.iterations, sol.status, True)
        return ControlOutput(u.copy(), stats, predicted)

    def _fallback(self, start: float, iterations: int, status: str) -> ControlOutput:
        if self._plan is not None and self._plan_index < len(self._plan):
            u = self._plan[self._plan_index]
            self._plan_index += 1
        else:
            u = self._u_prev
        u = np.clip(np.nan_to_num(u, nan=0.0), self.u_lo, self.u_hi)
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
