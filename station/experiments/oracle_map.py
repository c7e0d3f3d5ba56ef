"""The simulation's true wind as a wind map: the ceiling a learned map can reach.

`OracleWindMap(field)` answers `WindField.wind_at` (station/common/lifecycle.py) with the mean of
the emulated wind (the fan jets without their turbulence, uniform winds as they are, gusts at
t = 0), confidence 1 everywhere. For experiments and tests only: the station never knows the
true wind, and the control room may not import the simulation.

`gridded()` samples it once at the cell centres of the arena's wind map grid
(station/estimation/wind_map.py) and answers from that grid as a learned map does (the same
trilinear query, one gather a tick): what `rgblimp bench` flies, so the bench times the query the
station pays rather than this class's exact evaluation, a Python loop over the points.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sim_device.wind import FanJet, WindSum
from station.estimation.wind_map import WindGrid, WindMap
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

    def gridded(self, arena: Arena | None = None) -> GriddedOracle:
        """This wind on the cells of `arena`'s wind map (`WindMap.empty`), confidence 1."""
        cells = WindMap.empty(arena)
        centres = cells.cell_centres()
        mean = np.array([self._mean(self.field, p) for p in centres.reshape(-1, 3)])
        grid = WindGrid(
            cells.origin_ned_m, cells.cell_m, mean.reshape(centres.shape), np.ones(cells.shape)
        )
        return GriddedOracle(grid, self.repeat_m)


class GriddedOracle:
    """`OracleWindMap.gridded`: a `WindGrid`, x wrapped into the arena as lockstep's."""

    def __init__(self, grid: WindGrid, repeat_m: float | None = None):
        self.grid, self.repeat_m = grid, repeat_m

    def _wrapped(self, p_ned_m: np.ndarray) -> np.ndarray:
        points = np.asarray(p_ned_m, dtype=float).reshape(-1, 3)
        if self.repeat_m is None:
            return points
        points = points.copy()
        x = points[:, 0]
        points[:, 0] = np.where(x >= 0, np.fmod(x, self.repeat_m), x)
        return points

    def wind_and_confidence_at(self, p_ned_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.grid.wind_and_confidence_at(self._wrapped(p_ned_m))

    def wind_at(self, p_ned_m: np.ndarray) -> np.ndarray:
        return self.wind_and_confidence_at(p_ned_m)[0]

    def confidence_at(self, p_ned_m: np.ndarray) -> np.ndarray:
        return self.wind_and_confidence_at(p_ned_m)[1]
