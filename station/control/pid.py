"""The classical PID baseline (paper §V) as a Controller: heading and lateral offset through δy,
altitude through δx and thrust.

Lateral, a cascade of three loops from slow to fast:
    ψ_ref = −clamp(kp_y·y + ki_y·∫y + kd_y·ẏ, ±psi_ref_max)      (lateral offset → heading)
    φ_ref =  clamp(kp_ψ·e_ψ + ki_ψ·∫e_ψ − kd_ψ·ψ̇, ±roll_ref_max)   (heading → roll)
    δy    =  clamp(δy_per_roll·φ_ref + kp_φ·(φ_ref − φ) − kd_φ·p)  (roll → moving mass)
with e_ψ = ψ_ref − ψ.
δy > 0 moves the mass to the right: the vehicle rolls right and, through roll-induced lift,
turns right (MODEL.md: δy = 15 mm → roll ≈ 7°, yaw rate ≈ 17°/s), so δy_per_roll is the static
feed-forward and the roll loop only corrects it. In a crosswind, ∫y supplies the crab angle.

Longitudinal: with e_h = h_ref − h (altitude error, h = −p_z) and ḣ = −ṗ_z,
    δx = clamp(δx_trim − (kp_h·e_h + ki_h·∫e_h − kd_h·ḣ) + kq·q)   (too low → mass aft → nose up)
    F  = clamp(F_trim + kf_h·e_h)                                  (too low → more thrust)

Anti-windup: an integrator only integrates while its loop's output is not saturated or while the
error drives the output back from its limit (conditional integration), and each integral is
clamped. Outputs are clamped to the vehicle's input bounds (VehicleParams.input_bounds_si); the
command is always finite (non-finite estimates give the trim command and status "bad estimate").

Gains (settings units: mm, gf, m, rad, s) were tuned on the lockstep plant with actuator dynamics
and the pose-filter estimator (station/estimation/pose_filter.py): first by hand from the static
gains of MODEL.md (loop bandwidths about 3:1 apart from roll to heading to lateral), then by a
coordinate search over each gain (×/÷ 1.5 steps, two rounds) minimising the sum of the closed-loop
cost (station/flight/metrics.py) over calm, headwind-1.0 and crosswind-1.0 flights, which it brought
from far above the open loop's to well under it. `python -m station.experiments.pid_tuning`
reproduces it (prints, writes nothing; the figures: docs/experiments.md, PID tuning). The search
drove every integral gain to zero: on 7–10 s flights the transients dominate. The defaults keep
small lateral and altitude integrals anyway, so that a steady offset (a uniform wind, a trim error)
is removed, at a small cost on the tuning set. The gains below are rounded.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from firmware_protocol.state import DOWN, EAST, EULER, OMEGA_BODY, STATE_SIZE, V_BODY
from station.common.lifecycle import ControlOutput, SolveStats, StateEstimate
from station.model.dynamics import rotation_body_to_ned
from station.params.arena import paper_arena
from station.params.vehicle import VehicleParams, arm_command_si


@dataclass(frozen=True)
class PidSettings:
    altitude_ref_m: float = field(default_factory=lambda: paper_arena().release.altitude_m)
    # lateral offset → heading reference
    lateral_kp_rad_per_m: float = 0.36
    lateral_ki_rad_per_ms: float = 0.05
    lateral_kd_rad_s_per_m: float = 0.44
    lateral_integral_limit_ms: float = 4.0
    psi_ref_max_rad: float = 0.31
    # heading → roll reference
    heading_kp: float = 0.36
    """rad of roll per rad of heading error."""
    heading_ki_per_s: float = 0.0
    heading_kd_s: float = 0.68
    heading_integral_limit_rad_s: float = 0.5
    roll_ref_max_rad: float = 0.17
    # roll → δy
    delta_y_per_roll_mm_per_rad: float = 80.0
    """Static feed-forward: MODEL.md's δy = 15 mm ↔ roll ≈ 7°."""
    roll_kp_mm_per_rad: float = 60.0
    roll_kd_mm_s_per_rad: float = 13.3
    # altitude → δx and thrust
    delta_x_trim_mm: float = 10.0
    altitude_kp_mm_per_m: float = 17.8
    altitude_ki_mm_per_ms: float = 3.0
    altitude_kd_mm_s_per_m: float = 17.8
    altitude_integral_limit_ms: float = 3.0
    pitch_rate_kq_mm_s_per_rad: float = 0.0
    thrust_trim_gf: float = 10.0
    thrust_kp_gf_per_m: float = 7.5


def _clamp(value: float, lo: float, hi: float) -> float:
    return min(hi, max(lo, value))


class _Integrator:
    """∫e dt with conditional integration (anti-windup) and a clamp."""

    def __init__(self, limit: float):
        self.limit = limit
        self.value = 0.0

    def update(self, error: float, dt: float, saturated_sign: int) -> None:
        """saturated_sign: +1/−1 if the loop output is at its upper/lower limit through +error."""
        if saturated_sign * error > 0:
            return
        self.value = _clamp(self.value + error * dt, -self.limit, self.limit)


class PidController:
    """Controller protocol (station/common/lifecycle.py); see the module docstring for the laws."""

    def __init__(self, params: VehicleParams, settings: PidSettings | None = None):
        if params.arm is None:
            raise ValueError("the PID baseline is defined for the continuum-arm vehicle")
        self.params = params
        self.settings = settings or PidSettings()
        lower, upper = params.input_bounds_si()
        self._lower = np.array(lower)
        self._upper = np.array(upper)
        self.setup()

    def setup(self) -> None:
        s = self.settings
        self._int_y = _Integrator(s.lateral_integral_limit_ms)
        self._int_psi = _Integrator(s.heading_integral_limit_rad_s)
        self._int_h = _Integrator(s.altitude_integral_limit_ms)
        self._t_prev: float | None = None

    def _trim(self) -> np.ndarray:
        s = self.settings
        u = arm_command_si(s.thrust_trim_gf, s.delta_x_trim_mm, 0.0)
        return np.clip(u, self._lower, self._upper)

    def step(self, estimate: StateEstimate, t_s: float) -> ControlOutput:
        # perf_counter only measures the step for its statistics; control time is t_s.
        start = time.perf_counter()
        x = np.asarray(estimate.x, dtype=float)
        if x.shape != (STATE_SIZE,) or not np.all(np.isfinite(x)):
            return ControlOutput(
                u=self._trim(), stats=SolveStats(status="bad estimate", success=False)
            )
        s = self.settings
        dt = 0.0 if self._t_prev is None else max(0.0, t_s - self._t_prev)
        self._t_prev = t_s
        phi, theta, psi = x[EULER]
        p_rate, q_rate, r_rate = x[OMEGA_BODY]
        p_dot = np.array(rotation_body_to_ned(ca.DM(x[EULER]))) @ x[V_BODY]
        psi_dot = (math.sin(phi) * q_rate + math.cos(phi) * r_rate) / math.cos(theta)

        # Lateral offset → heading reference.
        y, y_dot = x[EAST], p_dot[EAST]
        psi_cmd = s.lateral_kp_rad_per_m * y + s.lateral_ki_rad_per_ms * self._int_y.value
        psi_cmd += s.lateral_kd_rad_s_per_m * y_dot
        psi_ref = -_clamp(psi_cmd, -s.psi_ref_max_rad, s.psi_ref_max_rad)
        self._int_y.update(y, dt, _sat_sign(psi_cmd, s.psi_ref_max_rad))

        # Heading → roll reference.
        e_psi = math.remainder(psi_ref - psi, 2 * math.pi)
        roll_cmd = s.heading_kp * e_psi + s.heading_ki_per_s * self._int_psi.value
        roll_cmd -= s.heading_kd_s * psi_dot
        roll_ref = _clamp(roll_cmd, -s.roll_ref_max_rad, s.roll_ref_max_rad)
        self._int_psi.update(e_psi, dt, _sat_sign(roll_cmd, s.roll_ref_max_rad))

        # Roll → δy.
        dy_mm = s.delta_y_per_roll_mm_per_rad * roll_ref + s.roll_kp_mm_per_rad * (roll_ref - phi)
        dy_mm -= s.roll_kd_mm_s_per_rad * p_rate

        # Altitude → δx and thrust.
        e_h = s.altitude_ref_m - (-x[DOWN])
        h_dot = -p_dot[DOWN]
        dx_mm = s.delta_x_trim_mm - s.altitude_kp_mm_per_m * e_h
        dx_mm -= s.altitude_ki_mm_per_ms * self._int_h.value
        dx_mm += s.altitude_kd_mm_s_per_m * h_dot + s.pitch_rate_kq_mm_s_per_rad * q_rate
        thrust_gf = s.thrust_trim_gf + s.thrust_kp_gf_per_m * e_h

        u_raw = arm_command_si(thrust_gf, dx_mm, dy_mm)
        u = np.clip(u_raw, self._lower, self._upper)
        # δx falls with +e_h: it is "saturated in the direction of +e_h" at its lower bound.
        dx_sat = -1 if u_raw[1] <= self._lower[1] else (1 if u_raw[1] >= self._upper[1] else 0)
        self._int_h.update(e_h, dt, -dx_sat)
        elapsed_ms = (time.perf_counter() - start) * 1e3
        return ControlOutput(u=u, stats=SolveStats(solve_time_ms=elapsed_ms))


def _sat_sign(command: float, limit: float) -> int:
    if command >= limit:
        return 1
    if command <= -limit:
        return -1
    return 0
