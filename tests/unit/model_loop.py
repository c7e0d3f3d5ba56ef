"""A test harness, not a flight: the MHE and MPC against their own CasADi model as the plant.

For unit-testing the estimator and the controller in isolation: truth = RK4 of the unsaturated
model with substeps, pose noise like the mocap (0.8 mm RMS position, 0.1° RMS attitude by
default), constant wind switched on at `wind_start_s`, no actuator lag, no safety supervisor.
Every flight the station's commands report is flown by the flight core in one of its shells
(`station.simulation.lockstep` on the plant, `station.runtime` on a device).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from station.common.lifecycle import Controller, Estimator
from station.model.dynamics import NX, VehicleModel
from station.params.vehicle import VehicleParams, arm_command_si


@dataclass(frozen=True)
class ModelFlight:
    duration_s: float = 6.0
    dt_s: float = 0.025
    truth_substeps: int = 4
    wind_ned_mps: tuple[float, float, float] = (0.0, 1.0, 0.0)
    wind_start_s: float = 0.0
    position_noise_m: float = 0.8e-3
    attitude_noise_rad: float = np.deg2rad(0.1)
    start_altitude_m: float = 1.5
    start_speed_mps: float = 1.0
    seed: int = 0


@dataclass
class FlightRecord:
    t_s: np.ndarray
    x_true: np.ndarray
    x_hat: np.ndarray
    wind_true: np.ndarray
    wind_hat: np.ndarray
    u: np.ndarray
    mhe_ms: list[float] = field(default_factory=list)
    mpc_ms: list[float] = field(default_factory=list)
    mhe_ok: list[bool] = field(default_factory=list)
    mpc_ok: list[bool] = field(default_factory=list)
    mhe_iters: list[int] = field(default_factory=list)
    mpc_iters: list[int] = field(default_factory=list)

    def tracking_cost(self, q_diag: np.ndarray, x_des: np.ndarray) -> float:
        """Σ_k ‖x_k − x_des‖²_Q along the true trajectory: the closed-loop cost to compare."""
        dev = self.x_true - x_des
        return float(np.sum(dev**2 * q_diag))


def trim_state(params: VehicleParams, flight: ModelFlight) -> np.ndarray:
    x = np.zeros(NX)
    x[2] = -flight.start_altitude_m
    x[6] = flight.start_speed_mps
    return x


def fly(
    params: VehicleParams,
    estimator: Estimator,
    controller: Controller,
    flight: ModelFlight = ModelFlight(),
    x0: np.ndarray | None = None,
    u0: np.ndarray | None = None,
) -> FlightRecord:
    """Lockstep: pose → estimator → controller → plant, one sample per tick."""
    rng = np.random.default_rng(flight.seed)
    plant = VehicleModel(params, saturate=False).discrete(flight.dt_s, flight.truth_substeps)
    n = int(round(flight.duration_s / flight.dt_s))
    x = trim_state(params, flight) if x0 is None else np.array(x0, float)
    u = arm_command_si(10.0, 0.0, 0.0) if u0 is None else np.array(u0, float)
    rec = FlightRecord(
        t_s=np.arange(n) * flight.dt_s,
        x_true=np.zeros((n, NX)),
        x_hat=np.zeros((n, NX)),
        wind_true=np.zeros((n, 3)),
        wind_hat=np.zeros((n, 3)),
        u=np.zeros((n, 3)),
    )
    sigma = np.array([flight.position_noise_m] * 3 + [flight.attitude_noise_rad] * 3)
    for k in range(n):
        t = k * flight.dt_s
        wind = np.array(flight.wind_ned_mps) if t >= flight.wind_start_s else np.zeros(3)
        pose = x[:6] + sigma * rng.standard_normal(6)
        est = estimator.step(pose, u, t)
        out = controller.step(est, t)
        rec.x_true[k], rec.x_hat[k], rec.wind_true[k] = x, est.x, wind
        rec.wind_hat[k], rec.u[k] = est.wind_ned_mps, out.u
        rec.mhe_ms.append(est.stats.solve_time_ms)
        rec.mpc_ms.append(out.stats.solve_time_ms)
        rec.mhe_ok.append(est.stats.success)
        rec.mpc_ok.append(out.stats.success)
        rec.mhe_iters.append(est.stats.iterations)
        rec.mpc_iters.append(out.stats.iterations)
        u = out.u
        x = np.asarray(plant(x, u, wind)).ravel()
    return rec
