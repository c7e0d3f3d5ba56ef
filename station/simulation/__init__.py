"""The simulation shells (the composition root: may import sim_device): the lockstep runner
around the flight core, the emulated vehicle as a child process, the arena's winds."""

from __future__ import annotations

from typing import TYPE_CHECKING

from station.common.lazy import lazy_exports

# Each module and the names it exports, imported on first use (station/common/lazy.py).
_EXPORTS = {
    "emulated_vehicle": "EmulatedVehicle",
    "lockstep": "FlightResult FlightSettings run_flight",
    "winds": "wind_field",
}

if TYPE_CHECKING:
    from station.simulation.emulated_vehicle import EmulatedVehicle as EmulatedVehicle
    from station.simulation.lockstep import FlightResult as FlightResult
    from station.simulation.lockstep import FlightSettings as FlightSettings
    from station.simulation.lockstep import run_flight as run_flight
    from station.simulation.winds import wind_field as wind_field

__getattr__, __all__ = lazy_exports(__name__, _EXPORTS)
