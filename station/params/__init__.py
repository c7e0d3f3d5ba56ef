"""Parameters as data: the vehicles (`vehicles/*.toml`) and the arena and experiment
(`arenas/*.toml`), each read strictly into frozen dataclasses, and written back
(`write_vehicle`)."""

from __future__ import annotations

from station.params.arena import Arena, load_arena, paper_arena
from station.params.vehicle import (
    GF_TO_N,
    ActuatorLags,
    VehicleParams,
    arm_command_si,
    arm_command_wire,
    available_vehicles,
    load_vehicle,
)
from station.params.vehicle_file import vehicle_toml, write_vehicle

__all__ = [
    "ActuatorLags",
    "Arena",
    "GF_TO_N",
    "VehicleParams",
    "arm_command_si",
    "arm_command_wire",
    "available_vehicles",
    "load_arena",
    "load_vehicle",
    "paper_arena",
    "vehicle_toml",
    "write_vehicle",
]
