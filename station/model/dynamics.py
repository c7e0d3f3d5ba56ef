"""The controller's model of the vehicle: MODEL.md's equations of motion in CasADi.

State x = [p_ned_m (3), euler_rad (φ, θ, ψ; ZYX) (3), v_body_mps (3), omega_body_radps (3)],
wind w = v_w in the inertial (NED) frame, inputs u in SI: for the continuum-arm vehicle
[thrust_n, delta_x_m, delta_y_m], for the original vehicle [thrust_left_n, thrust_right_n,
gondola_x_m]. The plant in `sim_device` implements the same page of physics in numpy; a test checks
that the two agree when the plant's extra effects are off and this model's saturation is off.

Two differences from the plant are deliberate: the controller saturates α and β to where the
aerodynamic fits hold (`saturate=True`), and the speed used for α and β is regularised so that the
expressions stay differentiable at zero airspeed.
"""

from __future__ import annotations

from math import factorial
from typing import TypeVar

import casadi as ca

from firmware_protocol.state import EULER, OMEGA_BODY, POSE, STATE_SIZE, V_BODY
from station.params.vehicle import VehicleParams

NX = STATE_SIZE
NU = 3
NW = 3
STATE_NAMES = (
    "p_n_m", "p_e_m", "p_d_m",
    "phi_rad", "theta_rad", "psi_rad",
    "u_mps", "v_mps", "w_mps",
    "p_radps", "q_radps", "r_radps",
)  # fmt: skip
POSE_SIZE = POSE.stop - POSE.start
"""The measured output h(x): position and Euler angles (what motion capture gives)."""

Expr = TypeVar("Expr", ca.SX, ca.MX, ca.DM)
"""A CasADi matrix: symbolic (SX, MX) or numeric (DM); a function of one gives the same kind."""

_SERIES_TERMS = 12
# Taylor coefficients in z = γ² of (1 − cos γ)/γ² and sin γ/γ; exact to machine precision for
# γ up to about 3 rad (the arm's limits reach 1.6 rad) and free of the 0/0 at δ = 0.
_ONE_MINUS_COS_OVER_SQ = [(-1) ** k / factorial(2 * k + 2) for k in range(_SERIES_TERMS)]
_SIN_OVER = [(-1) ** k / factorial(2 * k + 1) for k in range(_SERIES_TERMS)]


def _horner(coefficients: list[float], z: ca.SX) -> ca.SX:
    acc = coefficients[-1] * z + coefficients[-2]
    for c in reversed(coefficients[:-2]):
        acc = acc * z + c
    return acc


def skew(a: ca.SX) -> ca.SX:
    """[a]×, so that skew(a) @ b = a × b."""
    return ca.vertcat(
        ca.horzcat(0, -a[2], a[1]),
        ca.horzcat(a[2], 0, -a[0]),
        ca.horzcat(-a[1], a[0], 0),
    )


def rotation_body_to_ned(euler: Expr) -> Expr:
    """R(φ, θ, ψ) = R_z(ψ) R_y(θ) R_x(φ), body → inertial."""
    phi, theta, psi = euler[0], euler[1], euler[2]
    cf, sf = ca.cos(phi), ca.sin(phi)
    ct, st = ca.cos(theta), ca.sin(theta)
    cp, sp = ca.cos(psi), ca.sin(psi)
    return ca.vertcat(
        ca.horzcat(ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp),
        ca.horzcat(ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp),
        ca.horzcat(-st, sf * ct, cf * ct),
    )


def euler_rate_matrix(euler: ca.SX) -> ca.SX:
    """J(e) with ė = J(e) ω_b for ZYX Euler angles."""
    phi, theta = euler[0], euler[1]
    cf, sf = ca.cos(phi), ca.sin(phi)
    ct, tt = ca.cos(theta), ca.tan(theta)
    return ca.vertcat(
        ca.horzcat(1, sf * tt, cf * tt),
        ca.horzcat(0, cf, -sf),
        ca.horzcat(0, sf / ct, cf / ct),
    )


def _inverse_3x3(a: ca.SX) -> ca.SX:
    """Closed-form inverse: far cheaper to differentiate than a generic symbolic solve."""
    c00 = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
    c01 = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
    c02 = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
    det = a[0, 0] * c00 + a[0, 1] * c01 + a[0, 2] * c02
    adj = ca.vertcat(
        ca.horzcat(
            c00, a[0, 2] * a[2, 1] - a[0, 1] * a[2, 2], a[0, 1] * a[1, 2] - a[0, 2] * a[1, 1]
        ),
        ca.horzcat(
            c01, a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0], a[0, 2] * a[1, 0] - a[0, 0] * a[1, 2]
        ),
        ca.horzcat(
            c02, a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1], a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
        ),
    )
    return adj / det


class VehicleModel:
    """Symbolic dynamics of one vehicle, and the CasADi functions built from them."""

    def __init__(
        self, params: VehicleParams, *, saturate: bool = True, speed_eps_mps: float = 1e-3
    ):
        self.params = params
        self.saturate = saturate
        self.speed_eps_mps = speed_eps_mps
        x = ca.SX.sym("x", NX)
        u = ca.SX.sym("u", NU)
        w = ca.SX.sym("w", NW)
        self.f = ca.Function("f", [x, u, w], [self.derivatives(x, u, w)], ["x", "u", "w"], ["xdot"])
        self.h = ca.Function("h", [x], [x[POSE]], ["x"], ["pose"])

    # -- the physics -------------------------------------------------------------------------
    def moving_mass_position(self, u: ca.SX) -> ca.SX:
        """r̄(u): where the moving mass sits, body frame, metres."""
        arm = self.params.arm
        if arm is not None:
            dx, dy = u[1], u[2]
            d, length = arm.cable_distance_m, arm.backbone_length_m
            z = (dx * dx + dy * dy) / (d * d)
            f1 = _horner(_ONE_MINUS_COS_OVER_SQ, z)
            f2 = _horner(_SIN_OVER, z)
            return ca.vertcat(
                length * dx * f1 / d, length * dy * f1 / d, arm.base_depth_m + length * f2
            )
        gondola = self.params.require_gondola()
        return ca.vertcat(u[2], gondola.gondola_position_m[1], gondola.gondola_position_m[2])

    def thrust_wrench(self, u: ca.SX, r_bar: ca.SX) -> tuple[ca.SX, ca.SX]:
        """Propulsive force and moment about the centre of buoyancy, body frame."""
        arm = self.params.arm
        if arm is not None:
            force = ca.vertcat(u[0], 0, 0)
            return force, ca.cross(ca.DM(arm.thrust_point_m), force)
        gondola = self.params.require_gondola()
        total = u[0] + u[1]
        spacing = gondola.propeller_half_spacing_m
        moment = ca.vertcat(0, total * r_bar[2], (u[0] - u[1]) * spacing)
        return ca.vertcat(total, 0, 0), moment

    def derivatives(self, x: ca.SX, u: ca.SX, wind_ned: ca.SX | ca.DM) -> ca.SX:
        p = self.params
        euler, v, omega = x[EULER], x[V_BODY], x[OMEGA_BODY]
        g = p.environment.gravity_mps2
        m, m_bar = p.mass.hull_mass_kg, p.mass.moving_mass_kg
        m_t = m + m_bar
        r_bar = self.moving_mass_position(u)
        l_g = m * ca.DM(p.mass.hull_com_m) + m_bar * r_bar
        inertia = ca.diag(ca.DM(p.mass.inertia_kgm2)) - m_bar * skew(r_bar) @ skew(r_bar)

        rot = rotation_body_to_ned(euler)
        down_in_body = rot.T @ ca.DM([0, 0, 1])
        v_r = v - rot.T @ wind_ned
        speed_sq = ca.sumsqr(v_r)
        speed = ca.sqrt(speed_sq + self.speed_eps_mps**2)
        # atan2 written as the half-angle formula, so its derivative stays finite at zero airspeed.
        in_plane = ca.sqrt(v_r[0] ** 2 + v_r[2] ** 2 + self.speed_eps_mps**2)
        alpha = 2 * ca.atan(v_r[2] / (in_plane + v_r[0]))
        beta = ca.asin(v_r[1] / speed)
        if self.saturate:
            lo, hi = p.aero.alpha_range_rad
            alpha = ca.fmin(ca.fmax(alpha, lo), hi)
            beta = ca.fmin(ca.fmax(beta, -p.aero.beta_limit_rad), p.aero.beta_limit_rad)

        a = p.aero
        qbar = 0.5 * p.environment.air_density_kgpm3 * speed_sq * a.reference_area_m2
        drag = qbar * (a.drag[0] + a.drag[1] * alpha**2 + a.drag[2] * beta**2)
        side = qbar * (a.side[0] + a.side[1] * alpha**2 + a.side[2] * beta)
        lift = qbar * (a.lift[0] + a.lift[1] * alpha + a.lift[2] * beta**2)
        t_x = qbar * (a.roll_moment_m[0] + a.roll_moment_m[1] * alpha + a.roll_moment_m[2] * beta)
        t_y = qbar * (
            a.pitch_moment_m[0] + a.pitch_moment_m[1] * alpha + a.pitch_moment_m[2] * beta**4
        )
        t_z = qbar * (a.yaw_moment_m[0] + a.yaw_moment_m[1] * alpha + a.yaw_moment_m[2] * beta)
        ca_, sa, cb, sb = ca.cos(alpha), ca.sin(alpha), ca.cos(beta), ca.sin(beta)
        r_vb = ca.vertcat(
            ca.horzcat(ca_ * cb, -ca_ * sb, -sa),
            ca.horzcat(sb, cb, 0),
            ca.horzcat(sa * cb, -sa * sb, ca_),
        )
        f_aero = r_vb @ ca.vertcat(-drag, side, -lift)
        damping = ca.DM(a.rate_damping_nms) * omega
        t_aero = r_vb @ (ca.vertcat(t_x, t_y, t_z) + damping)
        f_thrust, t_thrust = self.thrust_wrench(u, r_bar)

        rhs_force = (
            m_t * ca.cross(v, omega)
            + ca.cross(ca.cross(omega, l_g), omega)
            + (m_t - p.mass.buoyancy_kg) * g * down_in_body
            + f_aero
            + f_thrust
        )
        rhs_moment = (
            ca.cross(l_g, ca.cross(v, omega))
            + ca.cross(inertia @ omega, omega)
            + ca.cross(l_g, g * down_in_body)
            + t_aero
            + t_thrust
        )
        # Block elimination of [[m_t·1, −[l_g]×], [[l_g]×, I_t]] [v̇; ω̇] = rhs.
        lx = skew(l_g)
        reduced = inertia + lx @ lx / m_t
        omega_dot = _inverse_3x3(reduced) @ (rhs_moment - lx @ rhs_force / m_t)
        v_dot = (rhs_force + lx @ omega_dot) / m_t
        p_dot = rot @ v
        euler_dot = euler_rate_matrix(euler) @ omega
        return ca.vertcat(p_dot, euler_dot, v_dot, omega_dot)

    # -- discretisation ----------------------------------------------------------------------
    def discrete(self, dt_s: float, substeps: int = 1) -> ca.Function:
        """x_{k+1} = F(x_k, u_k, w): RK4 with zero-order-hold input and wind over `dt_s`."""
        x = ca.SX.sym("x", NX)
        u = ca.SX.sym("u", NU)
        w = ca.SX.sym("w", NW)
        h = dt_s / substeps
        xk = x
        for _ in range(substeps):
            k1 = self.f(xk, u, w)
            k2 = self.f(xk + h / 2 * k1, u, w)
            k3 = self.f(xk + h / 2 * k2, u, w)
            k4 = self.f(xk + h * k3, u, w)
            xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return ca.Function("F", [x, u, w], [xk], ["x", "u", "w"], ["x_next"])
