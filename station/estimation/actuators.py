"""What the actuators produce, predicted from the commands the device reports applying.

The firmware reports its output (Telemetry thrust_gf, delta_x_mm, delta_y_mm: the setpoint after
its limits and watchdog), not what the propeller and the cable winches produce: neither is
measured on board. They lag the output (MODEL.md; the vehicle file's [actuators] table): thrust
as a first-order lag, the moving mass as a first-order lag with a rate limit. The estimator needs
what acted over the last interval, so `ActuatorModel` integrates that lag exactly over each
interval with the reported output held, and returns the mean actuator state over the interval.

The plant (sim_device/actuators.py) integrates the same law with its own code, from the same
vehicle table (DESIGN.md example 3; tests/unit/test_actuator_model.py checks they agree).
"""

from __future__ import annotations

import math

import numpy as np

from station.params.vehicle import VehicleParams


def _lag(y0: float, c: float, tau: float, rate: float, dt: float) -> tuple[float, float]:
    """(value after dt, mean over dt) of ẏ = clip((c − y)/τ, −rate, rate) from y0, c held."""
    if dt <= 0:
        return y0, y0
    e0 = c - y0
    sign = 1.0 if e0 >= 0 else -1.0
    area = 0.0
    y, left = y0, dt
    # Rate-limited while the error exceeds rate·τ: a straight ramp.
    if abs(e0) > rate * tau:
        t_ramp = min(left, (abs(e0) - rate * tau) / rate)
        area += (y + 0.5 * sign * rate * t_ramp) * t_ramp
        y += sign * rate * t_ramp
        left -= t_ramp
    if left > 0:  # then the exponential approach
        decay = math.exp(-left / tau)
        e = c - y
        area += c * left - e * tau * (1.0 - decay)
        y = c - e * decay
    return y, area / dt


class ActuatorModel:
    """Thrust and moving-mass states from the reported commands; see the module docstring."""

    def __init__(self, params: VehicleParams) -> None:
        a = params.actuators
        self._taus = (a.thrust_time_constant_s, a.mass_time_constant_s, a.mass_time_constant_s)
        self._rates = (math.inf, a.mass_rate_limit_mps, a.mass_rate_limit_mps)
        if params.gondola is not None:  # two propellers and the gondola
            self._taus = (
                a.thrust_time_constant_s,
                a.thrust_time_constant_s,
                a.mass_time_constant_s,
            )
            self._rates = (math.inf, math.inf, a.mass_rate_limit_mps)
        self.state: np.ndarray | None = None
        """What the actuators produce now (SI); None before the first report."""

    def reset(self) -> None:
        self.state = None

    def step(self, reported: np.ndarray, dt_s: float) -> np.ndarray:
        """The mean actuator output over the last `dt_s` (the reported output held over it);
        the first report is taken as the actuators' state."""
        c = np.asarray(reported, dtype=float)
        if self.state is None:
            self.state = c.copy()
            return c.copy()
        mean = np.empty(3)
        for i in range(3):
            self.state[i], mean[i] = _lag(
                float(self.state[i]), float(c[i]), self._taus[i], self._rates[i], dt_s
            )
        return mean
