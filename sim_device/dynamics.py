"""The plant's continuous dynamics: the "truth" physics of MODEL.md, numpy at the boundary.

`derivatives(params, x, u, wind_ned_mps)` is a pure function of the state, the input and the wind.
It is written independently of the controller's CasADi model (station/model/dynamics.py) from the
same page of physics, so a test can check that the two agree. Unlike the controller's model it does
not saturate α or β: the plant is the truth, and the fits are extrapolated as they are.

State x (12): p_ned_m (3), euler ZYX (φ, θ, ψ) rad (3), v_body_mps (3), ω_body_radps (3).
Input u (3), SI: paper vehicle (params.arm) [F_n, δx_m, δy_m]; original vehicle (params.gondola)
[F_left_n, F_right_n, gondola_x_m] with the gondola's y, z from params.gondola.gondola_position_m.
Wind: inertial (NED) velocity of the air, m/s.

The inner arithmetic is on Python floats rather than 3-vectors of numpy: numpy's per-call overhead
made one evaluation several times slower (docs/experiments.md, Plant), and the plant evaluates
this millions of times in a campaign.

`params` is anything with the attributes of `sim_device.vehicle.VehicleParameters` (a station
VehicleParams, checked structurally); this module must not import station.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from firmware_protocol.state import EULER, HEAVE, PITCH_RATE, ROLL_RATE, SURGE, SWAY, YAW_RATE
from firmware_protocol.state import STATE_SIZE as STATE_SIZE
from sim_device.vehicle import ArmParameters, GondolaParameters, VehicleParameters

INPUT_SIZE = 3
_STILL_AIR_MPS = 1e-9
"""Below this airspeed α and β are defined as 0 (the aerodynamic forces vanish with V² anyway)."""

Vec = tuple[float, float, float]
Mat = tuple[Vec, Vec, Vec]


def _cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _vec(entry: Callable[[int], float]) -> Vec:
    return (entry(0), entry(1), entry(2))


def _mat(entry: Callable[[int, int], float]) -> Mat:
    return (
        (entry(0, 0), entry(0, 1), entry(0, 2)),
        (entry(1, 0), entry(1, 1), entry(1, 2)),
        (entry(2, 0), entry(2, 1), entry(2, 2)),
    )


def _matvec(m: Mat, v: Vec) -> Vec:
    return (
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    )


def _tmatvec(m: Mat, v: Vec) -> Vec:
    """mᵀ v"""
    return (
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    )


def _solve3(a: Mat, b: Vec) -> Vec:
    """a⁻¹ b by Cramer's rule (a is a well-conditioned inertia here)."""
    c0 = _cross(a[1], a[2])
    c1 = _cross(a[2], a[0])
    c2 = _cross(a[0], a[1])
    det = a[0][0] * c0[0] + a[0][1] * c0[1] + a[0][2] * c0[2]
    # Rows of adj(a) are the columns of [c0 c1 c2]: a⁻¹ = [c0 c1 c2] / det.
    return (
        (c0[0] * b[0] + c1[0] * b[1] + c2[0] * b[2]) / det,
        (c0[1] * b[0] + c1[1] * b[1] + c2[1] * b[2]) / det,
        (c0[2] * b[0] + c1[2] * b[1] + c2[2] * b[2]) / det,
    )


def _rotation(phi: float, theta: float, psi: float) -> Mat:
    c_phi, s_phi = math.cos(phi), math.sin(phi)
    c_th, s_th = math.cos(theta), math.sin(theta)
    c_psi, s_psi = math.cos(psi), math.sin(psi)
    return (
        (
            c_th * c_psi,
            s_phi * s_th * c_psi - c_phi * s_psi,
            c_phi * s_th * c_psi + s_phi * s_psi,
        ),
        (
            c_th * s_psi,
            s_phi * s_th * s_psi + c_phi * c_psi,
            c_phi * s_th * s_psi - s_phi * c_psi,
        ),
        (-s_th, s_phi * c_th, c_phi * c_th),
    )


def rotation_body_to_ned(euler_rad: Any) -> np.ndarray:
    """R (body → inertial) for ZYX Euler angles (φ, θ, ψ): R = R_z(ψ) R_y(θ) R_x(φ)."""
    phi, theta, psi = (float(a) for a in euler_rad)
    return np.array(_rotation(phi, theta, psi))


def air_data(v_rel_body_mps: Any) -> tuple[float, float, float]:
    """(V, α, β) of the air-relative body velocity; α = β = 0 when V is ~0."""
    vx, vy, vz = (float(c) for c in v_rel_body_mps)
    speed = math.sqrt(vx * vx + vy * vy + vz * vz)
    if speed < _STILL_AIR_MPS:
        return speed, 0.0, 0.0
    return speed, math.atan2(vz, vx), math.asin(min(1.0, max(-1.0, vy / speed)))


def arm_mass_position_m(arm: ArmParameters, delta_x_m: float, delta_y_m: float) -> np.ndarray:
    """r̄(δx, δy) of the continuum arm (MODEL.md), exact, with no 0/0 at δ = 0.

    With γ = δ/d the formula is r̄ = [0, 0, h] + L·[(δx/d)·f(γ), (δy/d)·f(γ), sin(γ)/γ] where
    f(γ) = (1 − cos γ)/γ² = ½·(sin(γ/2)/(γ/2))²; both ratios are taken as 1 below γ = 1e-8,
    where their series differ from 1 by less than 1e-17.
    """
    return np.array(_arm_mass_position(arm, float(delta_x_m), float(delta_y_m)))


def _sinc(a: float) -> float:
    return math.sin(a) / a if abs(a) > 1e-8 else 1.0


def _arm_mass_position(arm: ArmParameters, delta_x_m: float, delta_y_m: float) -> Vec:
    d = arm.cable_distance_m
    length = arm.backbone_length_m
    gamma = math.hypot(delta_x_m, delta_y_m) / d
    half = _sinc(0.5 * gamma)
    f = 0.5 * half * half
    return (
        length * delta_x_m / d * f,
        length * delta_y_m / d * f,
        arm.base_depth_m + length * _sinc(gamma),
    )


def moving_mass_position_m(params: VehicleParameters, u: Any) -> np.ndarray:
    """Body-frame position of the moving mass (arm tip or gondola) for input u."""
    return np.array(_mass_position(params, float(u[1]), float(u[2])))


def _gondola(params: VehicleParameters) -> GondolaParameters:
    """The gondola of a vehicle without an arm (one of the two is always there)."""
    gondola = params.gondola
    if gondola is None:
        raise ValueError(f"vehicle {params.name!r} has neither a moving-mass arm nor a gondola")
    return gondola


def _mass_position(params: VehicleParameters, u1: float, u2: float) -> Vec:
    arm = params.arm
    if arm is not None:
        return _arm_mass_position(arm, u1, u2)
    _, y, z = _gondola(params).gondola_position_m
    return (u2, float(y), float(z))


def _thrust_wrench(params: VehicleParameters, u: Vec, r_mass: Vec) -> tuple[Vec, Vec]:
    """Body-frame thrust force and moment about the centre of buoyancy."""
    arm = params.arm
    if arm is not None:
        force = (u[0], 0.0, 0.0)
        return force, _cross(arm.thrust_point_m, force)
    total = u[0] + u[1]
    half_spacing = _gondola(params).propeller_half_spacing_m
    # ABNODE's convention: both propellers act at the gondola depth; their difference yaws.
    return (total, 0.0, 0.0), (0.0, total * r_mass[2], (u[0] - u[1]) * half_spacing)


def _aero_wrench(params: VehicleParameters, v_rel: Vec, omega: Vec) -> tuple[Vec, Vec]:
    """Body-frame aerodynamic force and moment (with rate damping), α and β unsaturated."""
    aero = params.aero
    speed, alpha, beta = air_data(v_rel)
    q_area = 0.5 * params.environment.air_density_kgpm3 * speed * speed * aero.reference_area_m2
    a2, b2 = alpha * alpha, beta * beta
    cd, cs, cl = aero.drag, aero.side, aero.lift
    cmx, cmy, cmz = aero.roll_moment_m, aero.pitch_moment_m, aero.yaw_moment_m
    wind_axes_force = (
        -q_area * (cd[0] + cd[1] * a2 + cd[2] * b2),
        q_area * (cs[0] + cs[1] * a2 + cs[2] * beta),
        -q_area * (cl[0] + cl[1] * alpha + cl[2] * b2),
    )
    k = aero.rate_damping_nms
    wind_axes_moment = (
        q_area * (cmx[0] + cmx[1] * alpha + cmx[2] * beta) + k[0] * omega[0],
        q_area * (cmy[0] + cmy[1] * alpha + cmy[2] * b2 * b2) + k[1] * omega[1],
        q_area * (cmz[0] + cmz[1] * alpha + cmz[2] * beta) + k[2] * omega[2],
    )
    # R_v^b = R_y(−α) R_z(β), velocity (wind-axis) frame to body frame; the damping K·ω is
    # rotated with the moments, as ABNODE identified it.
    ca, sa, cb, sb = math.cos(alpha), math.sin(alpha), math.cos(beta), math.sin(beta)
    r_vb = ((ca * cb, -ca * sb, -sa), (sb, cb, 0.0), (sa * cb, -sa * sb, ca))
    return _matvec(r_vb, wind_axes_force), _matvec(r_vb, wind_axes_moment)


def derivatives(params: VehicleParameters, x: Any, u: Any, wind_ned_mps: Any) -> np.ndarray:
    """ẋ = f(x, u, v_w) of MODEL.md for either vehicle (see the module docstring for layouts)."""
    xs = [float(c) for c in x]
    us = (float(u[0]), float(u[1]), float(u[2]))
    wind = (float(wind_ned_mps[0]), float(wind_ned_mps[1]), float(wind_ned_mps[2]))
    phi, theta, psi = xs[EULER]
    v: Vec = (xs[SURGE], xs[SWAY], xs[HEAVE])
    omega: Vec = (xs[ROLL_RATE], xs[PITCH_RATE], xs[YAW_RATE])
    mass = params.mass
    g = params.environment.gravity_mps2

    r_bi = _rotation(phi, theta, psi)
    down_body = r_bi[2]  # Rᵀ e_z, gravity's direction in the body frame, is R's last row
    r_mass = _mass_position(params, us[1], us[2])
    m_bar = mass.moving_mass_kg
    m_hull = mass.hull_mass_kg
    m_total = m_hull + m_bar
    com = mass.hull_com_m
    l_g = _vec(lambda i: m_hull * com[i] + m_bar * r_mass[i])
    # I_t = I − m̄ [r̄]×² = I + m̄ (|r̄|² 1 − r̄ r̄ᵀ)
    r2 = r_mass[0] ** 2 + r_mass[1] ** 2 + r_mass[2] ** 2
    inertia = _mat(
        lambda i, j: (
            (mass.inertia_kgm2[i] + m_bar * r2 if i == j else 0.0) - m_bar * r_mass[i] * r_mass[j]
        )
    )

    wind_body = _tmatvec(r_bi, wind)
    v_rel = (v[0] - wind_body[0], v[1] - wind_body[1], v[2] - wind_body[2])
    f_aero, t_aero = _aero_wrench(params, v_rel, omega)
    f_thrust, t_thrust = _thrust_wrench(params, us, r_mass)

    v_x_w = _cross(v, omega)
    w_l_w = _cross(_cross(omega, l_g), omega)
    net_weight = (m_total - mass.buoyancy_kg) * g
    force = _vec(
        lambda i: (
            m_total * v_x_w[i] + w_l_w[i] + net_weight * down_body[i] + f_aero[i] + f_thrust[i]
        )
    )
    l_vw = _cross(l_g, v_x_w)
    iw_w = _cross(_matvec(inertia, omega), omega)
    l_gravity = _cross(l_g, (g * down_body[0], g * down_body[1], g * down_body[2]))
    torque = _vec(lambda i: l_vw[i] + iw_w[i] + l_gravity[i] + t_aero[i] + t_thrust[i])

    # Block elimination of [[m_t·1, −[l]×], [[l]×, I_t]] [v̇; ω̇] = [force; torque]:
    # v̇ = (force + l × ω̇)/m_t, hence (I_t + [l]×²/m_t) ω̇ = torque − l × force/m_t,
    # with [l]×² = l lᵀ − |l|² 1.
    l2 = l_g[0] ** 2 + l_g[1] ** 2 + l_g[2] ** 2
    reduced = _mat(
        lambda i, j: inertia[i][j] + (l_g[i] * l_g[j] - (l2 if i == j else 0.0)) / m_total
    )
    l_f = _cross(l_g, force)
    omega_dot = _solve3(reduced, _vec(lambda i: torque[i] - l_f[i] / m_total))
    l_wd = _cross(l_g, omega_dot)
    v_dot = _vec(lambda i: (force[i] + l_wd[i]) / m_total)

    p_dot = _matvec(r_bi, v)
    c_phi, s_phi = math.cos(phi), math.sin(phi)
    t_th, c_th = math.tan(theta), math.cos(theta)
    euler_dot = (
        omega[0] + (s_phi * omega[1] + c_phi * omega[2]) * t_th,
        c_phi * omega[1] - s_phi * omega[2],
        (s_phi * omega[1] + c_phi * omega[2]) / c_th,
    )
    return np.array((*p_dot, *euler_dot, *v_dot, *omega_dot))
