"""Actuator dynamics the controller never sees: propeller thrust lag and moving-mass motion.

Each of the three inputs is either a thrust (first-order lag towards the command) or a moving-mass
position (a first-order lag whose rate is limited: ẏ = clip((c − y)/τ, −r, r), a servo that
follows smoothly and saturates on large steps). Commands are clamped to the vehicle's limits
before they reach the actuators, as the firmware does.

For the paper's vehicle the inputs are [F_n, δx_m, δy_m] (thrust, mass, mass); for the original
RGBlimp [F_left_n, F_right_n, gondola_x_m] (thrust, thrust, mass). `params` is anything with the
attributes of `sim_device.vehicle.VehicleParameters` (this module must not import station).

The time constants and the rate limit are the vehicle's (its file's [actuators] table, read
by attribute: `ActuatorParams.of(params)`); a caller may fly others (ideal actuators, a slower
arm) by passing its own `ActuatorParams`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim_device.vehicle import VehicleParameters

THRUST = "thrust"
MASS = "mass"


@dataclass(frozen=True)
class ActuatorParams:
    """Actuator dynamics; `enabled=False` gives ideal actuators (applied = clamped command)."""

    enabled: bool = True
    thrust_time_constant_s: float = 0.1
    """E: first-order lag of the propeller thrust."""
    mass_time_constant_s: float = 0.1
    """E: first-order lag of the moving-mass position (arm tip or gondola)."""
    mass_rate_limit_mps: float = 0.1
    """E: fastest the moving mass moves (100 mm/s)."""

    def __post_init__(self) -> None:
        if not self.enabled:
            return
        for name in ("thrust_time_constant_s", "mass_time_constant_s", "mass_rate_limit_mps"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(
                    f"ActuatorParams.{name} must be a positive finite number, got {value!r} "
                    "(use enabled=False for ideal actuators)"
                )

    @classmethod
    def of(cls, params: VehicleParameters) -> ActuatorParams:
        """The vehicle's own actuators (`params.actuators`, a VehicleParams table)."""
        a = params.actuators
        return cls(
            thrust_time_constant_s=a.thrust_time_constant_s,
            mass_time_constant_s=a.mass_time_constant_s,
            mass_rate_limit_mps=a.mass_rate_limit_mps,
        )


IDEAL_ACTUATORS = ActuatorParams(enabled=False)


def input_kinds(params: VehicleParameters) -> tuple[str, str, str]:
    """Which inputs are thrusts and which are moving-mass positions."""
    if params.arm is not None:
        return (THRUST, MASS, MASS)
    return (THRUST, THRUST, MASS)


def input_limits(params: VehicleParameters) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) bounds of the SI inputs: the vehicle's own (`input_bounds_si`)."""
    lower, upper = params.input_bounds_si()
    return np.array(lower, dtype=float), np.array(upper, dtype=float)


def neutral_inputs(params: VehicleParameters) -> np.ndarray:
    """Least thrust, moving mass at its nominal place (arm straight, gondola at its nominal x)."""
    lower, _ = input_limits(params)
    if params.arm is not None:
        return np.array([lower[0], 0.0, 0.0])
    if params.gondola is None:
        raise ValueError(f"vehicle {params.name!r} has neither a moving-mass arm nor a gondola")
    return np.array([lower[0], lower[1], params.gondola.gondola_position_m[0]])


def clamp_inputs(params: VehicleParameters, u: np.ndarray) -> np.ndarray:
    lower, upper = input_limits(params)
    return np.clip(np.asarray(u, dtype=float), lower, upper)


def actuator_rates(
    settings: ActuatorParams, kinds: tuple[str, ...], applied: np.ndarray, command: np.ndarray
) -> np.ndarray:
    """d(applied)/dt towards the (already clamped) command; zero for ideal actuators."""
    if not settings.enabled:
        return np.zeros(len(kinds))
    rates = np.empty(len(kinds))
    for i, kind in enumerate(kinds):
        error = command[i] - applied[i]
        if kind == THRUST:
            rates[i] = error / settings.thrust_time_constant_s
        else:
            limit = settings.mass_rate_limit_mps
            rates[i] = min(limit, max(-limit, error / settings.mass_time_constant_s))
    return rates
