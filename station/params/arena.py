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
import math
from collections.abc import Iterable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Literal

from station.common.settings import SettingsError, load_toml

Vec3 = tuple[float, float, float]
TakeoffMode = Literal["hold", "controlled"]
TAKEOFF_MODES: tuple[TakeoffMode, ...] = ("hold", "controlled")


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
    """The releaser's height; the vehicle starts at x = y = 0, level, at `heading_deg`."""
    takeoff_thrust_gf: float
    """The propeller's thrust while ARMED in the releaser (spinning when let go), and during a
    "hold" take-off."""
    takeoff_s: float
    """"hold" take-off: the take-off thrust is held this long after the release (δ = 0, no
    control), then the controller commands. Not used by a "controlled" take-off."""
    takeoff_mode: TakeoffMode = "hold"
    """"hold": the paper's take-off (above; the reference, and the default). "controlled": the
    controller steers from the release (the flight core's phase is "control" from the first
    tick, every command through the safety supervisor); until the MHE's horizon is full its
    wind is not used where a wind map is flown (station/control/mpc.py). Why: in a steady side
    wind the hull turns broadside during a 1 s hold before any controller acts
    (docs/experiments.md, Track holding)."""
    heading_deg: float = 0.0
    """The releaser's heading, degrees from +x (positive towards +y), within ±90°; 0: the
    paper's, along the arena. Why turn it: released at rest broadside to a steady side wind
    (the wind 90° off the nose), the hull is met by air where the plant's fits are
    extrapolated far beyond the range they were fitted on, and it turns out of the corridor
    before any controller can act; turned 45° into that wind it flies the arena
    (docs/experiments.md, Track holding). `release_heading_deg` suggests a heading for a
    wind."""
    ready_tolerance_m: float = 0.15
    """Readiness: the vehicle's mocap position within this distance of the release pose."""
    ready_heading_tolerance_deg: float = 15.0
    """Readiness: its heading within this many degrees of the release heading."""

    @property
    def position_ned_m(self) -> Vec3:
        """Where the releaser holds the vehicle: x = y = 0, `altitude_m` up (NED)."""
        return (0.0, 0.0, -self.altitude_m)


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
        if not -90.0 <= rel.heading_deg <= 90.0:
            raise SettingsError(
                f"arena {self.name!r}: release.heading_deg must be within ±90 (a heading off"
                f" +x, along the arena), got {rel.heading_deg:g}"
            )
        if not (rel.takeoff_thrust_gf > 0 and rel.takeoff_s >= 0):
            raise SettingsError(
                f"arena {self.name!r}: release.takeoff_thrust_gf > 0, takeoff_s ≥ 0"
            )
        problem = takeoff_mode_problem(
            rel.takeoff_mode, f"arena {self.name!r}: release.takeoff_mode"
        )
        if problem:
            raise SettingsError(problem)

    @property
    def hold_s(self) -> float:
        """How long after the release the take-off thrust is held before the controller
        commands (0 for a "controlled" take-off)."""
        return hold_s(self.release.takeoff_mode, self.release.takeoff_s)


def takeoff_mode_problem(mode: str, where: str) -> str:
    """What is wrong with a take-off mode, naming `where` ("" when it is one of TAKEOFF_MODES)."""
    if mode in TAKEOFF_MODES:
        return ""
    known = ", ".join(f"{m!r}" for m in TAKEOFF_MODES)
    return f"{where} must be one of {known}, got {mode!r}"


def hold_s(mode: str, takeoff_s: float) -> float:
    """The hold before the controller commands: `takeoff_s` for "hold", 0 for "controlled"."""
    return takeoff_s if mode == "hold" else 0.0


CALM_MPS = 0.05
"""`release_heading_deg`: a wind under this speed leaves the releaser along +x."""
ABEAM_DEG = 75.0
"""`release_heading_deg`: a wind from this far off the nose or more (abeam, with 15° to spare,
or behind it) turns the releaser."""


def release_heading_deg(wind_ned_mps: Iterable[float], max_turn_deg: float = 45.0) -> float:
    """A release heading (degrees from +x) for the steady wind `wind_ned_mps` met at the
    releaser: the nose turned `max_turn_deg` into the wind where the wind comes from abeam or
    behind it (from more than `ABEAM_DEG` off the nose) but not from within 45° of the tail;
    +x otherwise, and in calm air.

    Why: released at rest, the vehicle's sideslip is the angle between its nose and where the
    wind comes from, and broadside to it (the plant's fits extrapolated to β = ±90°) it turns out
    of the corridor. With the wind from behind, turning the nose towards it only brings it
    broadside; with the wind from ahead, along +x already flies. Measured at 0.3-0.7 m/s from
    every 5° with a controlled take-off (docs/experiments.md, Track holding). `max_turn_deg`:
    the track MPC's `max_crab_deg`, so the release asks for no more crab than the controller
    holds."""
    north, east, *_ = (float(c) for c in wind_ned_mps)
    if math.hypot(north, east) < CALM_MPS:
        return 0.0
    # Where the wind comes from, degrees from +x (rounded: the boundaries are whole degrees).
    source = round(math.degrees(math.atan2(-east, -north)), 6)
    if not ABEAM_DEG <= abs(source) < 135.0:
        return 0.0
    return math.copysign(min(max_turn_deg, abs(source)), source)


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
