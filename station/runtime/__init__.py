"""The real-time shell: the flight core on the wall clock, with the device session, the flight
state machine and readiness, the flight log and the snapshot for the dashboard."""

from __future__ import annotations

from typing import TYPE_CHECKING

from station.common.lazy import lazy_exports

# Each module and the names it exports, imported on first use (station/common/lazy.py).
_EXPORTS = {
    "flight_log": "FlightLog read_log",
    "flight_state": "FlightState FlightStateMachine Intent IntentKind",
    "loop": "StationConfig StationRuntime",
    "snapshot": "StationSnapshot",
}

if TYPE_CHECKING:
    from station.runtime.flight_log import FlightLog as FlightLog
    from station.runtime.flight_log import read_log as read_log
    from station.runtime.flight_state import FlightState as FlightState
    from station.runtime.flight_state import FlightStateMachine as FlightStateMachine
    from station.runtime.flight_state import Intent as Intent
    from station.runtime.flight_state import IntentKind as IntentKind
    from station.runtime.loop import StationConfig as StationConfig
    from station.runtime.loop import StationRuntime as StationRuntime
    from station.runtime.snapshot import StationSnapshot as StationSnapshot

__getattr__, __all__ = lazy_exports(__name__, _EXPORTS)
