"""The simulated wind of a scenario in an arena: the arena file's fans, sim_device's jets, and wind
files.

sim_device/wind.py models the winds but cannot read the station's files; this composition-root
module gives it the arena's fan sites (station/params/arena.py), so a scenario's fans stand
where the arena file says for the lockstep flights, the device emulator and the bound alike.

A scenario is a name (`calm`, `crosswind-1.0`, `uniform:vx,vy,vz`, ...; sim_device/wind.py) or a
wind file: a path ending in `.toml` wherever a scenario is accepted (`--wind F.toml`, and the
`--wind-file F` of fly, bench, compare, tune and campaign). The file's winds blow together (they
add up):

    name = "fan-moved"                  # optional: the name tables show (default: the file's stem)

    [[uniform]]                         # a steady wind everywhere, NED m/s
    velocity_ned_mps = [0.0, 0.3, 0.0]

    [[fan]]                             # a tower fan's turbulent plane jet
    speed_mps = 1.0                     # mean speed 2 m in front of it, at its height
    position_ned_m = [2.0, -2.0, -1.5]  # its outlet (NED: 1.5 m up is z = −1.5)
    direction_ned = [0.0, 1.0]          # where it blows, horizontal
    # or, instead of position and direction, site = "crosswind" | "headwind": the arena's fan
    # optional shape (sim_device/wind.py FanJet): slot_height_m, core_length_m,
    # outlet_half_width_m, spread_rate, intensity_far

    [[gust]]                            # a uniform gust in time (s from the release) or space
    velocity_ned_mps = [0.0, -0.5, 0.0]
    time_window_s = [2.0, 3.0]          # and/or x_window_m = [2.0, 3.0]
    ramp_s = 0.3                        # smooth edges (ramp_m for the x window)

Every table is optional, unknown keys are refused with the file and key named. Turbulence is
seeded by the flight's seed (one stream per fan, in the file's order; the first fan's is the
named scenarios', so a file with the arena's crosswind fan at 1.0 m/s is `crosswind-1.0`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from sim_device.wind import (
    FanJet,
    FanSite,
    FanSites,
    Gust,
    UniformWind,
    WindField,
    WindScenarioError,
    WindSum,
    parse_wind_scenario,
)
from station.common.settings import SettingsError, load_toml
from station.params.arena import Arena, Fan, paper_arena

WIND_FILE_SUFFIX = ".toml"


def _site(fan: Fan) -> FanSite:
    return FanSite(fan.position_ned_m, fan.direction)


def fan_sites(arena: Arena | None = None) -> FanSites:
    a = arena or paper_arena()
    return FanSites(headwind=_site(a.fans.headwind), crosswind=_site(a.fans.crosswind))


@dataclass(frozen=True)
class UniformEntry:
    velocity_ned_mps: tuple[float, float, float]


@dataclass(frozen=True)
class FanEntry:
    speed_mps: float
    site: Literal["headwind", "crosswind"] | None = None
    position_ned_m: tuple[float, float, float] | None = None
    direction_ned: tuple[float, float] | None = None
    slot_height_m: float = 1.0
    core_length_m: float = 0.6
    outlet_half_width_m: float = 0.15
    spread_rate: float = 0.11
    intensity_far: float = 0.25


@dataclass(frozen=True)
class GustEntry:
    velocity_ned_mps: tuple[float, float, float]
    time_window_s: tuple[float, float] | None = None
    x_window_m: tuple[float, float] | None = None
    ramp_s: float = 0.0
    ramp_m: float = 0.0


@dataclass(frozen=True)
class WindFile:
    name: str = ""
    uniform: tuple[UniformEntry, ...] = ()
    fan: tuple[FanEntry, ...] = ()
    gust: tuple[GustEntry, ...] = ()


def is_wind_file(scenario: str) -> bool:
    return scenario.strip().endswith(WIND_FILE_SUFFIX)


def load_wind_file(path: str | Path) -> WindFile:
    """The file's winds, strictly read; WindScenarioError naming the file and key otherwise."""
    try:
        return load_toml(WindFile, path)
    except SettingsError as exc:
        raise WindScenarioError(f"wind file {exc}") from None


def scenario_label(scenario: str) -> str:
    """What a table calls a scenario: its name, or a wind file's `name` (else its stem)."""
    if not is_wind_file(scenario):
        return scenario
    return load_wind_file(scenario).name or Path(scenario.strip()).stem


def _fan(entry: FanEntry, sites: FanSites, seed: int, where: str) -> FanJet:
    if entry.site is not None:
        if entry.position_ned_m is not None or entry.direction_ned is not None:
            raise WindScenarioError(f"{where}: give site or position_ned_m and direction_ned")
        site = sites.headwind if entry.site == "headwind" else sites.crosswind
        position, direction = site.position_ned_m, site.direction_ned
    elif entry.position_ned_m is None or entry.direction_ned is None:
        raise WindScenarioError(f"{where}: needs position_ned_m and direction_ned (or a site)")
    else:
        position, direction = entry.position_ned_m, entry.direction_ned
    positive = ("slot_height_m", "core_length_m", "outlet_half_width_m", "spread_rate")
    for key in positive:
        if not getattr(entry, key) > 0:
            raise WindScenarioError(f"{where}: {key} must be positive")
    try:
        return FanJet(
            entry.speed_mps, position, direction, seed=seed, slot_height_m=entry.slot_height_m,
            core_length_m=entry.core_length_m, outlet_half_width_m=entry.outlet_half_width_m,
            spread_rate=entry.spread_rate, intensity_far=entry.intensity_far,
        )  # fmt: skip
    except WindScenarioError as exc:
        raise WindScenarioError(f"{where}: {exc}") from None


def wind_from_file(path: str | Path, sites: FanSites, seed: int = 0) -> WindField:
    spec = load_wind_file(path)
    parts: list[WindField] = [UniformWind(u.velocity_ned_mps) for u in spec.uniform]
    for i, entry in enumerate(spec.fan):
        parts.append(_fan(entry, sites, seed + 1_000_003 * i, f"wind file {path}: fan {i + 1}"))
    for i, g in enumerate(spec.gust):
        try:
            parts.append(
                Gust(g.velocity_ned_mps, g.time_window_s, g.x_window_m, g.ramp_s, g.ramp_m)
            )
        except WindScenarioError as exc:
            raise WindScenarioError(f"wind file {path}: gust {i + 1}: {exc}") from None
    return WindSum(tuple(parts))


def wind_field(name: str, seed: int = 0, arena: Arena | None = None) -> WindField:
    """The scenario `name` (or wind file) in `arena` (the paper's by default);
    WindScenarioError if unknown or malformed."""
    if is_wind_file(name):
        return wind_from_file(name.strip(), fan_sites(arena), seed)
    return parse_wind_scenario(name, fan_sites(arena), seed=seed)
