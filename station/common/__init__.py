"""Shared vocabulary of every station room: user errors, strict TOML settings, the
estimator/controller lifecycle types, the percentile summary. Imports nothing else of the
station."""

from __future__ import annotations

from station.common.errors import UserError
from station.common.lifecycle import Controller, ControlOutput, Estimator, SolveStats, StateEstimate
from station.common.percentiles import percentile, summary
from station.common.settings import SettingsError, from_mapping, load_toml

__all__ = [
    "ControlOutput",
    "Controller",
    "Estimator",
    "SettingsError",
    "SolveStats",
    "StateEstimate",
    "UserError",
    "from_mapping",
    "load_toml",
    "percentile",
    "summary",
]
