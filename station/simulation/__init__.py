"""The simulation shells (the composition root: may import sim_device): the lockstep runner
around the flight core, the emulated vehicle as a child process, the arena's winds."""

from __future__ import annotations

from station.simulation.emulated_vehicle import EmulatedVehicle
from station.simulation.lockstep import FlightResult, FlightSettings, run_flight
from station.simulation.winds import wind_field

__all__ = ["EmulatedVehicle", "FlightResult", "FlightSettings", "run_flight", "wind_field"]
