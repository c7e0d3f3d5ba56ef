"""The world behind the emulated firmware: the plant as hardware, the floor, the mocap cameras.

`PlantHardware` is what the firmware drives (firmware.Hardware): thrust and moving-mass commands
go to the plant's actuator dynamics in SI, the releaser lets the plant go, the IMU reads the
plant's attitude and rates, the battery sags with thrust. `World` owns the plant, advances it
event by event (`advance_to`) so mocap frames are exposed at their exact capture times, and keeps
the vehicle on the floor once it lands (the plant itself has no ground). Time is passed in; the
emulator owns the clock.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from firmware_protocol.state import (
    DOWN,
    EAST,
    EULER,
    NORTH,
    OMEGA_BODY,
    P_NED,
    PITCH,
    ROLL,
    STATE_SIZE,
    V_BODY,
    YAW,
)
from firmware_protocol.units import arm_si_from_wire, arm_wire_from_si
from sim_device.actuators import ActuatorParams
from sim_device.mocap import MocapEmulator, MocapEmulatorConfig, MocapFrame
from sim_device.plant import Plant
from sim_device.vehicle import VehicleParameters
from sim_device.wind import WindField

BATTERY_FULL_V = 4.1
"""E: a 1S LiPo under no load, part charged."""
BATTERY_SAG_V_PER_GF = 0.01
"""E: internal resistance seen as volts lost per gram-force of thrust."""


def start_state(
    altitude_m: float, east_m: float = 0.0, yaw_rad: float = 0.0, north_m: float = 0.0
) -> np.ndarray:
    """In the releaser: at the arena origin (`east_m`, `north_m` aside), `altitude_m` up,
    heading +x (turned by `yaw_rad`), at rest."""
    x0 = np.zeros(STATE_SIZE)
    x0[NORTH] = north_m
    x0[DOWN] = -altitude_m
    x0[EAST] = east_m
    x0[YAW] = yaw_rad
    return x0


class ReleaseClockWind:
    """A wind field whose time runs from the release (`t0_s`, set when the releaser fires).

    Turbulence is a function of time; measured from the release, a seed gives the same gusts to
    a flight whenever it starts (an emulator runs seconds before the operator releases), so the
    lockstep and the real-time flights of one seed meet the same wind."""

    def __init__(self, inner: WindField) -> None:
        self.inner = inner
        self.t0_s = 0.0

    def wind_at(self, p_ned_m: np.ndarray, t_s: float) -> np.ndarray:
        return self.inner.wind_at(p_ned_m, t_s - self.t0_s)


class PlantHardware:
    """firmware.Hardware on top of a Plant whose inputs are [F_n, δx_m, δy_m]."""

    def __init__(
        self, plant: Plant, wind: ReleaseClockWind | None = None, battery_drop_v: float = 0.0
    ) -> None:
        self.plant = plant
        self._wind = wind
        self.battery_drop_v = battery_drop_v
        """A run-down battery (sim_device/faults.py): every reading this much lower."""
        self.released_at_s: float | None = None
        """Plant time when the releaser last fired (None: still in the releaser)."""

    def command(self, thrust_gf: float, delta_x_mm: float, delta_y_mm: float) -> None:
        self.plant.command(arm_si_from_wire(thrust_gf, delta_x_mm, delta_y_mm))

    def release(self) -> None:
        self.released_at_s = self.plant.t_s
        if self._wind is not None:
            self._wind.t0_s = self.plant.t_s
        self.plant.release()

    def imu(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        x = self.plant.state
        roll, pitch, yaw = (float(c) for c in x[EULER])
        p, q, r = (float(c) for c in x[OMEGA_BODY])
        return (roll, pitch, yaw), (p, q, r)

    def battery_v(self) -> float:
        return BATTERY_FULL_V - self.battery_drop_v - BATTERY_SAG_V_PER_GF * self.thrust_gf()

    def thrust_gf(self) -> float:
        return arm_wire_from_si(*self.plant.applied_inputs)[0]


class World:
    """Plant, wind, floor and mocap on one simulated clock (seconds)."""

    def __init__(
        self,
        params: VehicleParameters,
        *,
        wind: WindField,
        mocap: MocapEmulatorConfig,
        seed: int,
        start_altitude_m: float,
        actuator_params: ActuatorParams | None = None,
        t0_s: float = 0.0,
        start_east_m: float = 0.0,
        start_yaw_rad: float = 0.0,
        start_north_m: float = 0.0,
        battery_drop_v: float = 0.0,
    ) -> None:
        if params.arm is None:
            raise ValueError(
                f"vehicle {params.name!r} has no moving-mass arm: the protocol's Setpoint "
                "(thrust_gf, delta_x_mm, delta_y_mm) drives the rgblimp-q layout only"
            )
        self.wind = ReleaseClockWind(wind)
        # The firmware applies the limits (thrust may be cut to 0, below the flying minimum).
        self.plant = Plant(
            params,
            start_state(start_altitude_m, start_east_m, start_yaw_rad, start_north_m),
            u0=np.zeros(3),
            actuator_params=actuator_params,
            wind=self.wind,
            held=True,
            enforce_limits=False,
            t0_s=t0_s,
        )
        self.hardware = PlantHardware(self.plant, self.wind, battery_drop_v)
        self.mocap = MocapEmulator(mocap, seed=seed)
        self.landed = False
        self._deliveries: deque[float] = deque()

    @property
    def t_s(self) -> float:
        return self.plant.t_s

    def next_capture_s(self) -> float:
        return self.mocap.next_capture_s

    def next_delivery_s(self) -> float:
        return self._deliveries[0] if self._deliveries else math.inf

    def advance_to(self, t_s: float) -> None:
        """Integrate to `t_s`, exposing every mocap frame whose capture time falls on the way."""
        while self.mocap.next_capture_s <= t_s:
            self._integrate_to(self.mocap.next_capture_s)
            frame = self.mocap.capture(self.plant.state)
            if frame is not None:
                self._deliveries.append(frame.delivery_time_s)
        self._integrate_to(t_s)

    def delivered(self, t_s: float) -> list[MocapFrame]:
        """Mocap frames that reach the receiver by `t_s` (call advance_to(t_s) first)."""
        frames = self.mocap.delivered(t_s)
        for _ in frames:
            self._deliveries.popleft()
        return frames

    def _integrate_to(self, t_s: float) -> None:
        dt = t_s - self.plant.t_s
        if dt <= 1e-12:
            return
        self.plant.step(dt)
        x = self.plant.state
        if x[DOWN] >= 0.0 and not self.plant.held:
            # On the floor: stays where it touched down, upright in pitch and roll, at rest.
            x[DOWN] = 0.0
            x[ROLL] = x[PITCH] = 0.0
            self.plant.hold(x)
            self.landed = True

    def truth(self) -> dict[str, Any]:
        x = self.plant.state
        thrust_gf, delta_x_mm, delta_y_mm = arm_wire_from_si(*self.plant.applied_inputs)
        return {
            "t_s": self.plant.t_s,
            "p_ned_m": x[P_NED].tolist(),
            "euler_rad": x[EULER].tolist(),
            "v_body_mps": x[V_BODY].tolist(),
            "omega_body_radps": x[OMEGA_BODY].tolist(),
            "wind_ned_mps": self.plant.true_wind_ned_mps().tolist(),
            "thrust_gf": thrust_gf,
            "delta_x_mm": delta_x_mm,
            "delta_y_mm": delta_y_mm,
            "held": self.plant.held,
        }
