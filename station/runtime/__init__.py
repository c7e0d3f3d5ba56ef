"""The real-time shell: the flight core on the wall clock, with the device session, the flight
state machine and readiness, the flight log and the snapshot for the dashboard."""

from __future__ import annotations

from station.runtime.flight_log import FlightLog, read_log
from station.runtime.flight_state import FlightState, FlightStateMachine, Intent, IntentKind
from station.runtime.loop import StationConfig, StationRuntime
from station.runtime.snapshot import StationSnapshot

__all__ = [
    "FlightLog",
    "FlightState",
    "FlightStateMachine",
    "Intent",
    "IntentKind",
    "StationConfig",
    "StationRuntime",
    "StationSnapshot",
    "read_log",
]
