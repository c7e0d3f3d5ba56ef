"""The station's own flight logs (MCAP, station/runtime/flight_log.py) as recorded flights.

A log holds what the station saw and did: every mocap pose (/mocap), every command it sent
(/command, in the wire's units) and, from the emulator, the plant's truth (/truth, with the
inputs its actuators actually produced). `load_log_flight` turns one into the dataset's form
(`station.common.flight_csv.Flight`: 12 states and the applied inputs at 60 Hz) from the release on:

- time: a pose's `receive_time_s`, moved onto the records' clock by the smallest
  (t_s − receive_time_s) in the log (the two are the same clock in lockstep and may differ by a
  constant in real time);
- states: the poses interpolated onto a 60 Hz grid; v_b and ω_b from a Savitzky-Golay
  derivative of the poses (9 samples, quadratic: 0.13 s), rotated into the body frame. Model-free,
  so the fit is not fitted to the station's own estimator;
- inputs: the commands in force, through the station's actuator model (what the propeller and
  the moving mass produced, station/estimation/actuators.py) with the vehicle's time constants,
  or with the ones `fit_actuators` found.

`fit_actuators` identifies those time constants where a log has commands and applied values (the
emulator's /truth): the actuator model driven by the commands against the applied inputs, by
least squares on log τ. A real vehicle reports only its output (the command after its limits),
not what the propeller produced, so a real log leaves the time constants as they are.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from station.common.errors import UserError
from station.common.flight_csv import MIN_SAMPLES, SAMPLE_RATE_HZ, Flight
from station.common.log_reader import read_log
from station.estimation.actuators import ActuatorModel
from station.params.vehicle import ActuatorLags, VehicleParams, arm_command_si

DERIVATIVE_WINDOW = 9


@dataclass(frozen=True)
class LoggedFlight:
    path: Path
    release_s: float
    commands_t_s: np.ndarray
    commands_si: np.ndarray
    """(n, 3) every command sent, SI, in the vehicle's input order."""
    applied_t_s: np.ndarray | None
    applied_si: np.ndarray | None
    """(m, 3) what the actuators produced (the emulator's /truth), or None."""
    grid_t_s: np.ndarray
    states: np.ndarray


def _euler_rates_to_body(euler: np.ndarray, euler_dot: np.ndarray) -> np.ndarray:
    phi, theta = euler[:, 0], euler[:, 1]
    d_phi, d_theta, d_psi = euler_dot.T
    return np.column_stack(
        [
            d_phi - np.sin(theta) * d_psi,
            np.cos(phi) * d_theta + np.sin(phi) * np.cos(theta) * d_psi,
            -np.sin(phi) * d_theta + np.cos(phi) * np.cos(theta) * d_psi,
        ]
    )


def _rotations(euler: np.ndarray) -> np.ndarray:
    from sim_device.dynamics import rotation_body_to_ned

    return np.array([rotation_body_to_ned(e) for e in euler])


def read_flight_log(path: Path) -> LoggedFlight:
    """The poses, commands and applied inputs of one log, from the release on (UserError with
    the reason when the file is not a flight log or holds too little of a flight)."""
    try:
        records = read_log(path)
    except OSError as exc:
        raise UserError(f"{path}: cannot read: {exc.strerror or exc}") from None
    mocap = [r for r in records.get("/mocap", []) if r.get("pose_ned") is not None]
    commands = records.get("/command", [])
    if not mocap or not commands:
        raise UserError(
            f"{path}: no mocap poses or no commands; expected an MCAP flight log written by "
            "`rgblimp station --log` or `rgblimp fly --log`"
        )
    try:
        released = [c["t_s"] for c in commands if c.get("t_flight_s") is not None]
        release_s = float(released[0]) if released else float(commands[0]["t_s"])
        c_t = np.array([float(c["t_s"]) for c in commands])
        c_u = np.array(
            [arm_command_si(c["thrust_gf"], c["delta_x_mm"], c["delta_y_mm"]) for c in commands]
        )
        offset = min(float(r["t_s"]) - float(r["receive_time_s"]) for r in mocap)
        p_t = np.array([float(r["receive_time_s"]) for r in mocap]) + offset
        poses = np.array([r["pose_ned"] for r in mocap], dtype=float)
        truth = [r for r in records.get("/truth", []) if "thrust_gf" in r]
        a_t = np.array([float(r["t_s"]) for r in truth]) if truth else None
        a_u = (
            np.array(
                [arm_command_si(r["thrust_gf"], r["delta_x_mm"], r["delta_y_mm"]) for r in truth]
            )
            if truth
            else None
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise UserError(f"{path}: a record lacks a field or holds a wrong value: {exc}") from None
    keep = p_t >= release_s
    p_t, poses = p_t[keep], poses[keep]
    dt = 1.0 / SAMPLE_RATE_HZ
    grid = release_s + np.arange(0.0, (p_t[-1] - release_s) + 1e-9, dt) if len(p_t) else p_t
    if len(grid) < max(MIN_SAMPLES, DERIVATIVE_WINDOW):
        raise UserError(
            f"{path}: {len(grid)} samples at 60 Hz after the release; expected at least "
            f"{max(MIN_SAMPLES, DERIVATIVE_WINDOW)}"
        )
    return LoggedFlight(path, release_s, c_t, c_u, a_t, a_u, grid, _states(grid, p_t, poses, dt))


def _states(grid: np.ndarray, p_t: np.ndarray, poses: np.ndarray, dt: float) -> np.ndarray:
    from scipy.signal import savgol_filter

    pose = np.column_stack([np.interp(grid, p_t, poses[:, i]) for i in range(6)])
    rate = savgol_filter(pose, DERIVATIVE_WINDOW, 2, deriv=1, delta=dt, axis=0)
    rot = _rotations(pose[:, 3:6])
    v_body = np.einsum("kji,kj->ki", rot, rate[:, :3])
    omega = _euler_rates_to_body(pose[:, 3:6], rate[:, 3:6])
    return np.column_stack([pose, v_body, omega])


def _in_force(t: np.ndarray, c_t: np.ndarray, c_u: np.ndarray) -> np.ndarray:
    """The command in force at each time (the last sent at or before it; the first before)."""
    index = np.clip(np.searchsorted(c_t, t, side="right") - 1, 0, len(c_t) - 1)
    return c_u[index]


def applied_inputs(params: VehicleParams, log: LoggedFlight) -> np.ndarray:
    """(n, 3) what the actuators produced over each grid interval, from the commands."""
    model = ActuatorModel(params)
    dt = 1.0 / SAMPLE_RATE_HZ
    commands = _in_force(log.grid_t_s, log.commands_t_s, log.commands_si)
    return np.array([model.step(c, dt) for c in commands])


def as_flight(params: VehicleParams, log: LoggedFlight) -> Flight:
    return Flight(log.path.name, log.states, applied_inputs(params, log))


def with_actuators(params: VehicleParams, lags: ActuatorLags) -> VehicleParams:
    return dataclasses.replace(params, actuators=lags)


def _predicted(params: VehicleParams, log: LoggedFlight) -> np.ndarray:
    """The actuator model's state at each applied-value time, from the first applied value."""
    if log.applied_t_s is None or log.applied_si is None:
        raise ValueError("the log has no applied values")
    model = ActuatorModel(params)
    t, out = log.applied_t_s, np.empty_like(log.applied_si)
    model.step(log.applied_si[0], 0.0)
    out[0] = log.applied_si[0]
    for j in range(1, len(t)):
        # The command sent at a tick acts after it: the one in force over (t[j-1], t[j]].
        command = _in_force(np.array([t[j - 1]]), log.commands_t_s, log.commands_si)[0]
        model.step(command, float(t[j] - t[j - 1]))
        out[j] = model.state if model.state is not None else command
    return out


def fit_actuators(params: VehicleParams, logs: list[LoggedFlight]) -> dict[str, Any]:
    """The actuators' time constants and mass rate limit from commands against applied values;
    {"identified": False, "reason": ...} where no log has both or the commands never moved."""
    from scipy.optimize import least_squares

    usable = [g for g in logs if g.applied_si is not None and len(g.applied_si) > 2]
    if not usable:
        return {"identified": False, "reason": "no log has applied values (the emulator's /truth)"}
    moving = [g for g in usable if np.ptp(g.commands_si, axis=0).max() > 0]
    if not moving:
        return {"identified": False, "reason": "the commands never change in the logs"}
    lo, hi = (np.array(b) for b in params.input_bounds_si())
    span = np.maximum(hi - lo, 1e-6)
    names = ("thrust_time_constant_s", "mass_time_constant_s", "mass_rate_limit_mps")
    start = np.log([getattr(params.actuators, n) for n in names])

    def lags_of(z: np.ndarray) -> ActuatorLags:
        return ActuatorLags(*(float(v) for v in np.exp(z)))

    def residuals(z: np.ndarray) -> np.ndarray:
        trial = with_actuators(params, lags_of(z))
        parts = [
            ((_predicted(trial, g) - g.applied_si) / span).ravel()
            for g in moving
            if g.applied_si is not None
        ]
        return np.concatenate(parts)

    bounds = (np.log([0.005, 0.005, 0.005]), np.log([2.0, 2.0, 1.0]))
    result = least_squares(residuals, np.clip(start, *bounds), bounds=bounds, diff_step=1e-4)
    nominal_rms = float(np.sqrt(np.mean(residuals(np.clip(start, *bounds)) ** 2)))
    # A lag the commands never excite (a rate limit never reached) has no say in the fit: it
    # stays at the vehicle file's value, and the report says so.
    excited = np.linalg.norm(result.jac, axis=0) > 1e-9
    lags = lags_of(np.where(excited, result.x, start))
    return {
        "identified": True,
        "lags": lags,
        "values": {n: getattr(lags, n) for n in names},
        "nominal": {n: getattr(params.actuators, n) for n in names},
        "rms_nominal": nominal_rms,
        "rms": float(math.sqrt(np.mean(result.fun**2))),
        "not_excited": [n for n, e in zip(names, excited, strict=True) if not e],
        "samples": int(sum(len(g.applied_t_s) for g in moving if g.applied_t_s is not None)),
    }
