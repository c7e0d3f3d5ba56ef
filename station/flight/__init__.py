"""The flight core every shell calls each tick (estimator, controller, safety supervisor, the
end and abort rules), the catalogue of controllers, the station's counters and the metrics."""

from __future__ import annotations

from station.flight.catalogue import make_pair
from station.flight.core import FlightCore, FlightRules, TickInput, TickOutput
from station.flight.counters import station_counters
from station.flight.metrics import FlightMetrics, flight_metrics
from station.flight.safety import SafetyLimits, SafetySupervisor, Verdict

__all__ = [
    "FlightCore",
    "FlightMetrics",
    "FlightRules",
    "SafetyLimits",
    "SafetySupervisor",
    "TickInput",
    "TickOutput",
    "Verdict",
    "flight_metrics",
    "make_pair",
    "station_counters",
]
