"""The simulation's true wind as a wind map: the ceiling a learned map can reach.

`OracleWindMap(field)` answers `WindField.wind_at` (station/common/lifecycle.py) with the mean of
the emulated wind (the fan jets without their turbulence, uniform winds as they are, gusts at
t = 0), confidence 1 everywhere. For experiments and tests only: the station never knows the
true wind, and the control room may not import the simulation.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sim_device.wind import FanJet, WindSum
from station.params.arena import Arena
from station.simulation.winds import wind_field


class OracleWindMap:
    def __init__(self, field: Any, repeat_m: float | None = None):
        self.field = field
        self.repeat_m = repeat_m
        """The wind repeats along x with this period (lockstep's virtual long arena)."""

    @classmethod
    def of(
        cls, scenario: str, arena: Arena | None = None, repeat_m: float | None = None
    ) -> OracleWindMap:
        """The map of a wind scenario or wind file (station/simulation/winds.py)."""
        return cls(wind_field(scenario, 0, arena), repeat_m)

    def _mean(self, part: Any, p: np.ndarray) -> np.ndarray:
        if isinstance(part, WindSum):
            return sum((self._mean(q, p) for q in part.parts), np.zeros(3))
        if isinstance(part, FanJet):
            return part.mean_wind_at(p)
        return np.asarray(part.wind_at(p, 0.0), dtype=float)

    def wind_at(self, p_ned_m: np.ndarray) -> np.ndarray:
        points = np.asarray(p_ned_m, dtype=float).reshape(-1, 3).copy()
        if self.repeat_m is not None:
            x = points[:, 0]
            points[:, 0] = np.where(x >= 0, np.fmod(x, self.repeat_m), x)  # as lockstep's
        return np.array([self._mean(self.field, p) for p in points]).reshape(-1, 3)

    def confidence_at(self, p_ned_m: np.ndarray) -> np.ndarray:
        return np.ones(len(np.asarray(p_ned_m, dtype=float).reshape(-1, 3)))
