"""What the plant reads of a vehicle parameter set, as protocols a type checker can hold it to.

sim_device must not import station, yet it flies the station's vehicles: the plant, its dynamics,
its actuators and the world read a station `VehicleParams` by attribute. These protocols name
exactly the attributes they read, so the dependency is written down and checked (mypy verifies,
where the station hands its parameters over, that `VehicleParams` satisfies `VehicleParameters`)
without an import. Any other object with the same attributes serves too (a test's stand-in).

Members are read-only properties: the station's tables are frozen dataclasses, and the plant
never writes them. Units are in the names, as in the station's tables (SI unless the name says).
"""

from __future__ import annotations

from typing import Protocol

Vec3 = tuple[float, float, float]


class EnvironmentParameters(Protocol):
    @property
    def air_density_kgpm3(self) -> float: ...
    @property
    def gravity_mps2(self) -> float: ...


class MassParameters(Protocol):
    @property
    def buoyancy_kg(self) -> float:
        """The mass the buoyancy lifts: the upward force is buoyancy_kg · g."""
        ...

    @property
    def hull_mass_kg(self) -> float: ...
    @property
    def hull_com_m(self) -> Vec3:
        """Centre of mass of the stationary part, body frame, from the centre of buoyancy."""
        ...

    @property
    def moving_mass_kg(self) -> float: ...
    @property
    def inertia_kgm2(self) -> Vec3:
        """Diagonal of the stationary inertia about the centre of buoyancy."""
        ...


class AeroParameters(Protocol):
    """The aerodynamic fits of MODEL.md: coefficients (c0, cα, cβ) of each force and moment."""

    @property
    def reference_area_m2(self) -> float: ...
    @property
    def rate_damping_nms(self) -> Vec3: ...
    @property
    def drag(self) -> Vec3: ...
    @property
    def side(self) -> Vec3: ...
    @property
    def lift(self) -> Vec3: ...
    @property
    def roll_moment_m(self) -> Vec3: ...
    @property
    def pitch_moment_m(self) -> Vec3: ...
    @property
    def yaw_moment_m(self) -> Vec3: ...


class ArmParameters(Protocol):
    """The continuum-arm moving mass (the paper's vehicle); inputs F, δx, δy."""

    @property
    def cable_distance_m(self) -> float: ...
    @property
    def backbone_length_m(self) -> float: ...
    @property
    def base_depth_m(self) -> float: ...
    @property
    def thrust_point_m(self) -> Vec3: ...


class GondolaParameters(Protocol):
    """The twin-propeller gondola (the original RGBlimp); inputs F_l, F_r, x_g."""

    @property
    def gondola_position_m(self) -> Vec3: ...
    @property
    def propeller_half_spacing_m(self) -> float: ...


class ActuatorLagParameters(Protocol):
    """How the actuators follow a command (read by `ActuatorParams.of`)."""

    @property
    def thrust_time_constant_s(self) -> float: ...
    @property
    def mass_time_constant_s(self) -> float: ...
    @property
    def mass_rate_limit_mps(self) -> float: ...


class VehicleParameters(Protocol):
    """A vehicle as the plant sees it; exactly one of `arm` and `gondola` is not None."""

    @property
    def name(self) -> str: ...
    @property
    def environment(self) -> EnvironmentParameters: ...
    @property
    def mass(self) -> MassParameters: ...
    @property
    def aero(self) -> AeroParameters: ...
    @property
    def arm(self) -> ArmParameters | None: ...
    @property
    def gondola(self) -> GondolaParameters | None: ...
    @property
    def actuators(self) -> ActuatorLagParameters: ...
    def input_bounds_si(self) -> tuple[Vec3, Vec3]:
        """Lower and upper bounds of the SI inputs, in the order of the input vector."""
        ...
