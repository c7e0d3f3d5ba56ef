"""The arena and the experiment's constants: a data file like the vehicles' (`arenas/*.toml`).

Where the flight runs and what ends it (length, lateral limit, ceiling, floor), how it starts
(release altitude, take-off thrust and duration) and where the paper's fans stand. The station's
safety supervisor, the flight core, the controllers' references, the simulated wind scenarios,
the dashboard's scene and the metrics all read these numbers from here; `paper` is the arena of
the paper (every value with its source in the file). `load_arena(name_or_path)` reads one
strictly (station/common/settings.py): a lab flying its own arena writes its own file.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from station.common.settings import SettingsError, load_toml

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class ArenaLimits:
    length_m: float
    """The flight is over when x reaches it (NED north, along the arena)."""
    lateral_limit_m: float
    """The flight is aborted when |y| reaches it."""
    ceiling_m: float
    """Aborted above this altitude."""
    below_floor_m: float
    """Aborted below this altitude (a pose under the floor is nonsense)."""
    landed_m: float
    """At or below this altitude the vehicle has landed: the flight is over."""


@dataclass(frozen=True)
class Release:
    altitude_m: float
    """The releaser's height; the vehicle starts at x = y = 0, level, heading +x."""
    takeoff_thrust_gf: float
    takeoff_s: float
    """The take-off thrust is held this long after the release, then the controller commands."""
    ready_tolerance_m: float = 0.15
    """Readiness: the vehicle's mocap position within this distance of the release pose."""
    ready_heading_tolerance_deg: float = 15.0
    """Readiness: its heading within this many degrees of the release heading (+x)."""


@dataclass(frozen=True)
class Fan:
    position_m: Vec3
    """The outlet's centre: x, y (NED, m) and its height above the floor (m)."""
    direction: tuple[float, float]
    """Horizontal blowing direction, NED x and y (normalised by the wind model)."""

    @property
    def position_ned_m(self) -> Vec3:
        x, y, height = self.position_m
        return (x, y, -height)


@dataclass(frozen=True)
class Fans:
    headwind: Fan
    """The fan of the headwind-* scenarios."""
    crosswind: Fan
    """The fan of the crosswind-* scenarios."""


@dataclass(frozen=True)
class Arena:
    name: str
    description: str
    limits: ArenaLimits
    release: Release
    fans: Fans

    def __post_init__(self) -> None:
        lim, rel = self.limits, self.release
        if not (lim.length_m > 0 and lim.lateral_limit_m > 0):
            raise SettingsError(f"arena {self.name!r}: limits.length_m, lateral_limit_m > 0")
        if not lim.below_floor_m < lim.landed_m < rel.altitude_m < lim.ceiling_m:
            raise SettingsError(
                f"arena {self.name!r}: need limits.below_floor_m < landed_m < release.altitude_m"
                " < limits.ceiling_m"
            )
        if not (rel.ready_tolerance_m > 0 and 0 < rel.ready_heading_tolerance_deg <= 180):
            raise SettingsError(
                f"arena {self.name!r}: release.ready_tolerance_m > 0,"
                " 0 < ready_heading_tolerance_deg <= 180"
            )
        if not (rel.takeoff_thrust_gf > 0 and rel.takeoff_s >= 0):
            raise SettingsError(
                f"arena {self.name!r}: release.takeoff_thrust_gf > 0, takeoff_s ≥ 0"
            )


def arenas_dir() -> Path:
    return Path(str(resources.files("station.params") / "arenas"))


def load_arena(name_or_path: str | Path = "paper") -> Arena:
    """A shipped arena by name (`paper`), or a path to a TOML file of the same shape."""
    candidate = Path(name_or_path)
    if candidate.suffix == ".toml" or candidate.exists():
        return load_toml(Arena, candidate)
    shipped = arenas_dir() / f"{name_or_path}.toml"
    if not shipped.exists():
        known = ", ".join(sorted(p.stem for p in arenas_dir().glob("*.toml")))
        raise SettingsError(f"unknown arena {str(name_or_path)!r} (shipped: {known}; or a .toml)")
    return load_toml(Arena, shipped)


@functools.cache
def paper_arena() -> Arena:
    """The paper's arena: every default of the station's settings comes from it."""
    return load_arena("paper")
