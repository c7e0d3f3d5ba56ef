"""Shared vocabulary of every station room: user errors, strict TOML settings, the
estimator/controller lifecycle types, the percentile summary, the shared dataset's flight CSV
format. Imports nothing else of the station."""

from __future__ import annotations

from station.common.errors import UserError
from station.common.flight_csv import Flight, flight_files, load_flight
from station.common.lifecycle import (
    Controller,
    ControlOutput,
    Estimator,
    SolveStats,
    StateEstimate,
    WindField,
)
from station.common.percentiles import percentile, summary
from station.common.settings import SettingsError, from_mapping, load_toml

__all__ = [
    "ControlOutput",
    "Controller",
    "Estimator",
    "Flight",
    "SettingsError",
    "SolveStats",
    "StateEstimate",
    "UserError",
    "WindField",
    "flight_files",
    "from_mapping",
    "load_flight",
    "load_toml",
    "percentile",
    "summary",
]
