"""The Plant: the simulated vehicle that every simulation treats as the truth.

It integrates `dynamics.derivatives` with classical RK4 in fixed internal substeps, together with
the actuator states (thrust lag, moving-mass lag and rate limit, `actuators.py`), under a wind
field (`wind.py`) evaluated at the vehicle's position at each stage. Commands are clamped to the
vehicle's limits and held until the next `command()` call, as the firmware holds its last
setpoint. Before release (`hold()`), the vehicle sits in the releaser at its start pose: time
runs and the actuators respond, the pose stays and its velocities are zero.

Repeatability: the only randomness is the wind field's turbulence, fixed by the seed the field was
built with (`wind.parse_wind_scenario(name, seed)`), so the same seed, start and commands give a
bit-identical run.

`params` is a `sim_device.vehicle.VehicleParameters` (a station VehicleParams, checked
structurally); this module must not import station.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from firmware_protocol.state import OMEGA_BODY, P_NED, V_BODY
from sim_device import actuators, dynamics
from sim_device.vehicle import VehicleParameters
from sim_device.wind import UniformWind, WindField

DEFAULT_SUBSTEP_S = 0.01
"""Largest internal RK4 step: finer steps move a flight's end by a negligible amount
(tests/unit/test_plant.py; docs/experiments.md, Plant)."""


class PlantError(ValueError):
    """A non-finite or mis-shaped state, input or step, or a diverged integration."""


def _finite_vector(value: Any, size: int, what: str) -> np.ndarray:
    try:
        array = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise PlantError(f"{what}: expected {size} numbers, got {value!r}") from None
    if array.size != size:
        raise PlantError(f"{what}: expected {size} numbers, got {array.size}")
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        raise PlantError(
            f"{what}: element {int(bad[0])} is {float(array[bad[0]])}; expected a finite number"
        )
    return array


class Plant:
    """The simulated vehicle: state, actuators, wind; `step(dt)` advances it."""

    def __init__(
        self,
        params: VehicleParameters,
        x0: Any,
        *,
        u0: Any | None = None,
        actuator_params: actuators.ActuatorParams | None = None,
        wind: WindField | None = None,
        max_substep_s: float = DEFAULT_SUBSTEP_S,
        t0_s: float = 0.0,
        held: bool = False,
        enforce_limits: bool = True,
    ) -> None:
        if not (math.isfinite(max_substep_s) and max_substep_s > 0):
            raise PlantError(f"max_substep_s must be a positive number, got {max_substep_s!r}")
        self.params = params
        self.actuator_params = (
            actuators.ActuatorParams.of(params) if actuator_params is None else actuator_params
        )
        """The vehicle's actuators unless the caller flies others."""
        self.wind: WindField = wind if wind is not None else UniformWind()
        self.max_substep_s = float(max_substep_s)
        # Off only to replay recorded inputs exactly (validation against flight logs).
        self.enforce_limits = enforce_limits
        self._kinds = actuators.input_kinds(params)
        self._x = _finite_vector(x0, dynamics.STATE_SIZE, "initial state")
        self._t = float(t0_s)
        start = actuators.neutral_inputs(params) if u0 is None else u0
        self._requested = _finite_vector(start, dynamics.INPUT_SIZE, "initial input")
        self._command = self._clamp(self._requested)
        self._applied = self._command.copy()
        self._held = bool(held)
        if self._held:
            self._x[V_BODY] = self._x[OMEGA_BODY] = 0.0

    # -- ground truth ------------------------------------------------------------------------
    @property
    def t_s(self) -> float:
        return self._t

    @property
    def state(self) -> np.ndarray:
        """x = [p_ned_m, euler_rad, v_body_mps, omega_body_radps] (a copy)."""
        return self._x.copy()

    @property
    def applied_inputs(self) -> np.ndarray:
        """What the actuators are producing now (SI)."""
        return self._applied.copy()

    @property
    def commanded_inputs(self) -> np.ndarray:
        """The last command after clamping to the vehicle's limits (SI), as the firmware would."""
        return self._command.copy()

    @property
    def requested_inputs(self) -> np.ndarray:
        """The last command as given, before clamping (SI)."""
        return self._requested.copy()

    @property
    def held(self) -> bool:
        return self._held

    def true_wind_ned_mps(self) -> np.ndarray:
        """The wind at the vehicle's position now."""
        return np.asarray(self.wind.wind_at(self._x[P_NED], self._t), dtype=float)

    # -- control ------------------------------------------------------------------------------
    def command(self, u: Any) -> None:
        """Set the input (SI, the vehicle's input order); clamped, held until the next call."""
        self._requested = _finite_vector(u, dynamics.INPUT_SIZE, "input")
        self._command = self._clamp(self._requested)
        if not self.actuator_params.enabled:
            self._applied = self._command.copy()

    def _clamp(self, u: np.ndarray) -> np.ndarray:
        return actuators.clamp_inputs(self.params, u) if self.enforce_limits else u.copy()

    def hold(self, x_start: Any | None = None) -> None:
        """Put the vehicle in the releaser: pose fixed (at x_start's pose if given), at rest."""
        if x_start is not None:
            self._x = _finite_vector(x_start, dynamics.STATE_SIZE, "start state")
        self._x[V_BODY] = self._x[OMEGA_BODY] = 0.0
        self._held = True

    def release(self) -> None:
        self._held = False

    def set_state(self, x: Any) -> None:
        self._x = _finite_vector(x, dynamics.STATE_SIZE, "state")

    # -- integration --------------------------------------------------------------------------
    def step(self, dt_s: float) -> np.ndarray:
        """Advance by dt_s (in substeps of at most max_substep_s); returns the new state."""
        if not (math.isfinite(dt_s) and dt_s >= 0):
            raise PlantError(f"step: dt_s must be a finite number ≥ 0, got {dt_s!r}")
        if dt_s == 0:
            return self.state
        substeps = max(1, math.ceil(dt_s / self.max_substep_s - 1e-9))
        h = dt_s / substeps
        z = np.concatenate([self._x, self._applied])
        for _ in range(substeps):
            try:
                z = self._rk4(z, self._t, h)
            except (ArithmeticError, ValueError):
                z = np.full_like(z, np.nan)
            if not np.all(np.isfinite(z)):
                raise PlantError(
                    f"integration diverged near t = {self._t:.3f} s (last finite state "
                    f"{self._x.tolist()}, input {self._applied.tolist()})"
                )
            self._t += h
        self._x = z[: dynamics.STATE_SIZE]
        if self._held:
            self._x[V_BODY] = self._x[OMEGA_BODY] = 0.0
        self._applied = z[dynamics.STATE_SIZE :]
        return self.state

    def _rates(self, z: np.ndarray, t: float) -> np.ndarray:
        x = z[: dynamics.STATE_SIZE]
        applied = z[dynamics.STATE_SIZE :]
        act = actuators.actuator_rates(self.actuator_params, self._kinds, applied, self._command)
        if self._held:
            xdot = np.zeros(dynamics.STATE_SIZE)
        else:
            wind = self.wind.wind_at(x[P_NED], t)
            xdot = dynamics.derivatives(self.params, x, applied, wind)
        return np.concatenate([xdot, act])

    def _rk4(self, z: np.ndarray, t: float, h: float) -> np.ndarray:
        k1 = self._rates(z, t)
        k2 = self._rates(z + 0.5 * h * k1, t + 0.5 * h)
        k3 = self._rates(z + 0.5 * h * k2, t + 0.5 * h)
        k4 = self._rates(z + h * k3, t + h)
        return z + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
