"""Vehicle parameter sets: frozen dataclasses loaded from the TOML files in
`station/params/vehicles/`.

A parameter set is data, one file per vehicle, every value with its source beside it. The two
shipped sets are `rgblimp` (the original two-propeller vehicle with a 1-D gondola, identified in
ABNODE) and `rgblimp-q` (the paper's vehicle with a 2-DoF continuum-arm moving mass). Exactly one
of the `[arm]` and `[gondola]` tables says how the vehicle is actuated.

Units are SI throughout (kg, m, s, rad, N) except where the name says otherwise (`_gf`, `_mm`).
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from firmware_protocol.units import GF_TO_N, MM_TO_M, arm_si_from_wire, arm_wire_from_si
from station.common.settings import SettingsError, load_toml

Vec3 = tuple[float, float, float]


def arm_command_si(thrust_gf: float, delta_x_mm: float, delta_y_mm: float) -> np.ndarray:
    """SI [F N, δx m, δy m] of an arm command in the wire's units (gf, mm)."""
    return np.array(arm_si_from_wire(thrust_gf, delta_x_mm, delta_y_mm))


def arm_command_wire(u_si: np.ndarray) -> tuple[float, float, float]:
    """(thrust_gf, delta_x_mm, delta_y_mm) of an SI arm command [F N, δx m, δy m]."""
    return arm_wire_from_si(u_si[0], u_si[1], u_si[2])


@dataclass(frozen=True)
class Environment:
    air_density_kgpm3: float
    gravity_mps2: float


@dataclass(frozen=True)
class MassProperties:
    buoyancy_kg: float
    """Buoyancy expressed as the mass it lifts: the upward force is buoyancy_kg · g."""
    hull_mass_kg: float
    hull_com_m: Vec3
    """Centre of mass of the stationary part, body frame, from the centre of buoyancy."""
    moving_mass_kg: float
    inertia_kgm2: Vec3
    """Diagonal of the stationary inertia about the centre of buoyancy."""


@dataclass(frozen=True)
class Aerodynamics:
    reference_area_m2: float
    rate_damping_nms: Vec3
    """diag(K): damping moment K·ω (N·m·s/rad), rotated from the velocity frame like T_aero."""
    drag: Vec3
    """C_D = c0 + cα·α² + cβ·β²"""
    side: Vec3
    """C_S = c0 + cα·α² + cβ·β"""
    lift: Vec3
    """C_L = c0 + cα·α + cβ·β²"""
    roll_moment_m: Vec3
    """C_Tx = c0 + cα·α + cβ·β (metres)"""
    pitch_moment_m: Vec3
    """C_Ty = c0 + cα·α + cβ·β⁴ (metres)"""
    yaw_moment_m: Vec3
    """C_Tz = c0 + cα·α + cβ·β (metres)"""
    alpha_range_rad: tuple[float, float]
    """Where the fits hold; the controller's model saturates α to it."""
    beta_limit_rad: float
    """The controller's model saturates |β| to this."""


@dataclass(frozen=True)
class ContinuumArm:
    """The paper's 2-DoF moving mass on a cable-driven continuum arm; inputs F, δx, δy."""

    cable_distance_m: float
    backbone_length_m: float
    base_depth_m: float
    thrust_point_m: Vec3
    thrust_range_gf: tuple[float, float]
    delta_limit_mm: float


@dataclass(frozen=True)
class TwinPropellerGondola:
    """The original RGBlimp: two propellers and a gondola sliding along x; inputs F_l, F_r, x_g."""

    gondola_position_m: Vec3
    """Nominal gondola position; the x component is the actuated input."""
    gondola_x_range_m: tuple[float, float]
    propeller_half_spacing_m: float
    thrust_range_gf: tuple[float, float]
    """Per propeller."""


@dataclass(frozen=True)
class FlightLimits:
    forward_speed_range_mps: tuple[float, float]
    lateral_speed_limit_mps: float
    """|v_y| and |v_z| bound (the paper's 0 ≤ v_b bound cannot hold on these components)."""
    euler_limit_rad: float


@dataclass(frozen=True)
class ActuatorLags:
    """How the actuators follow a command (no measurement of the real ones is published; the
    defaults are estimates: a small propeller spins up in about a tenth of a second, the arm's
    cable winches move the mass at about 100 mm/s). The plant (sim_device) flies them; the
    station's actuator model (station/estimation/actuators.py) predicts them from the commands
    the device reports."""

    thrust_time_constant_s: float = 0.1
    """First-order lag of the propeller thrust."""
    mass_time_constant_s: float = 0.1
    """First-order lag of the moving mass (arm tip or gondola)."""
    mass_rate_limit_mps: float = 0.1
    """Fastest the moving mass moves."""

    def __post_init__(self) -> None:
        for name in ("thrust_time_constant_s", "mass_time_constant_s", "mass_rate_limit_mps"):
            if not getattr(self, name) > 0:
                raise SettingsError(f"actuators.{name} must be positive, got {getattr(self, name)}")


@dataclass(frozen=True)
class Battery:
    """What the station asks of the vehicle's battery before a flight (readiness,
    station/runtime/readiness.py); the device reports its voltage in every Telemetry."""

    min_ready_v: float = 3.6
    """Below this resting voltage the station is not READY. E: a 1S LiPo (the RGBlimp's) rests
    at 4.2 V full, about 3.7 V half charged and about 3.6 V with a fifth of its charge left
    (the usual LiPo discharge curve); below that, the voltage under the propeller's load sags
    toward the 3.0-3.3 V cut-off within a flight, so a flight is not started."""

    def __post_init__(self) -> None:
        if not 0 < self.min_ready_v < 10:
            raise SettingsError(
                f"battery.min_ready_v must be a 1S LiPo voltage (0-10 V), got {self.min_ready_v}"
            )


@dataclass(frozen=True)
class VehicleParams:
    name: str
    description: str
    environment: Environment
    mass: MassProperties
    aero: Aerodynamics
    limits: FlightLimits
    arm: ContinuumArm | None = None
    gondola: TwinPropellerGondola | None = None
    actuators: ActuatorLags = ActuatorLags()
    battery: Battery = Battery()

    def __post_init__(self) -> None:
        if (self.arm is None) == (self.gondola is None):
            raise SettingsError(
                f"vehicle {self.name!r}: exactly one of the tables [arm] and [gondola] is required"
            )
        for label, value in (
            ("mass.buoyancy_kg", self.mass.buoyancy_kg),
            ("mass.hull_mass_kg", self.mass.hull_mass_kg),
            ("aero.reference_area_m2", self.aero.reference_area_m2),
            ("environment.air_density_kgpm3", self.environment.air_density_kgpm3),
        ):
            if value <= 0:
                raise SettingsError(f"vehicle {self.name!r}: {label} must be positive, got {value}")
        if min(self.mass.inertia_kgm2) <= 0:
            raise SettingsError(f"vehicle {self.name!r}: mass.inertia_kgm2 must be positive")
        if self.arm is not None and self.arm.cable_distance_m <= 0:
            raise SettingsError(f"vehicle {self.name!r}: arm.cable_distance_m must be positive")

    @property
    def input_names(self) -> tuple[str, str, str]:
        """The controller's inputs, SI, in order."""
        if self.arm is not None:
            return ("thrust_n", "delta_x_m", "delta_y_m")
        return ("thrust_left_n", "thrust_right_n", "gondola_x_m")

    def input_bounds_si(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """Lower and upper bounds of the controller's inputs, SI, in `input_names` order."""
        if self.arm is not None:
            f_lo, f_hi = (v * GF_TO_N for v in self.arm.thrust_range_gf)
            d = self.arm.delta_limit_mm * MM_TO_M
            return (f_lo, -d, -d), (f_hi, d, d)
        gondola = self.require_gondola()
        f_lo, f_hi = (v * GF_TO_N for v in gondola.thrust_range_gf)
        x_lo, x_hi = gondola.gondola_x_range_m
        return (f_lo, f_lo, x_lo), (f_hi, f_hi, x_hi)

    def require_gondola(self) -> TwinPropellerGondola:
        """The gondola of a vehicle without the arm (`__post_init__` ensures one of the two)."""
        if self.gondola is None:
            raise SettingsError(
                f"vehicle {self.name!r}: exactly one of the tables [arm] and [gondola] is required"
            )
        return self.gondola


def vehicles_dir() -> Path:
    return Path(str(resources.files("station.params") / "vehicles"))


def available_vehicles() -> list[str]:
    return sorted(p.stem for p in vehicles_dir().glob("*.toml"))


def vehicle_path(name_or_path: str | Path) -> Path:
    """A shipped vehicle by name (`rgblimp-q`), or a path to a TOML file of the same shape."""
    candidate = Path(name_or_path)
    if candidate.suffix == ".toml" or candidate.exists():
        return candidate
    shipped = vehicles_dir() / f"{name_or_path}.toml"
    if not shipped.exists():
        known = ", ".join(available_vehicles())
        raise SettingsError(
            f"unknown vehicle {str(name_or_path)!r} (shipped: {known}; or give a .toml path)"
        )
    return shipped


def load_vehicle(name_or_path: str | Path) -> VehicleParams:
    path = vehicle_path(name_or_path)
    params = load_toml(VehicleParams, path)
    return params
