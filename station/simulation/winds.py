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

import numpy as np

from sim_device.wind import (
    SCENARIOS,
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


UNCALIBRATED = "-uncalibrated"
"""A named fan scenario with this suffix is the jet at its nominal speed, as before the
calibration (e.g. `crosswind-1.0-uncalibrated`)."""

PAPER_PROBE = {
    # MODEL.md, Reported results (paper §V): the mean of the paper's MHE estimate at the probe
    # (x m), along the fan's blowing direction, per fan setting.
    "crosswind-0.5": (3.0, 0.5),
    "crosswind-1.0": (3.0, 0.9),
    "headwind-0.5": (4.0, 0.3),
    "headwind-1.0": (4.0, 1.1),
}
REFERENCE_ALTITUDE_M = 1.5
"""The calibration's reference path: y = 0 at the release height (the paper's track)."""
PROBE_HALF_WIDTH_M = 0.25
"""The probe's window along x (as station/experiments/series.py averages the estimate)."""

CALIBRATED_SPEED_MPS = {
    "crosswind-0.5": 0.55,
    "crosswind-1.0": 1.0,
    "headwind-0.5": 0.3,
    "headwind-1.0": 1.1,
}
"""The jet's strength (its mean speed 2 m in front of the fan at its height, sim_device/wind.py
FanJet) each fan setting stands for: the emulated jet's steady wind averaged over the probe's
window on the paper's path (y = 0, 1.5 m up, the paper's arena) equals what the paper's MHE saw
there (`PAPER_PROBE`), which the paper says agreed with anemometer readings. Calibrated on the
path, not on what today's controllers meet: they sink to about 1.1 m and drift 0.8 m aside by
x = 3 m in the crosswind, into the jet's thin edge, so a fan calibrated to them would blow too
hard for a controller that holds the line and the height (and would chase every controller
change). The crosswind-1.0 jet already agreed; the other three did not. Evidence, before and
after, with what the vehicle meets and what the MHE estimates in closed loop (docs/experiments.md,
Fan calibration). `probe_mean_mps` recomputes the figure (a unit test holds the constants to
it)."""


def probe_mean_mps(name: str, arena: Arena | None = None) -> float:
    """The scenario's steady wind along its fan's direction, averaged over the probe's window on
    the calibration's reference path (see `CALIBRATED_SPEED_MPS`)."""
    x0, _ = PAPER_PROBE[name.removesuffix(UNCALIBRATED)]
    x = np.linspace(x0 - PROBE_HALF_WIDTH_M, x0 + PROBE_HALF_WIDTH_M, 101)
    path = np.stack([x, np.zeros_like(x), np.full_like(x, -REFERENCE_ALTITUDE_M)], axis=1)
    a = arena or paper_arena()
    fan = a.fans.headwind if name.startswith("headwind") else a.fans.crosswind
    direction = np.array([*fan.direction, 0.0]) / np.hypot(*fan.direction)
    return float(np.mean(mean_wind_at(wind_field(name, 0, a), path) @ direction))


def scenarios() -> dict[str, str]:
    """Every scenario name with what it is (sim_device's, and the uncalibrated fans)."""
    out = dict(SCENARIOS)
    for name in CALIBRATED_SPEED_MPS:
        strength = CALIBRATED_SPEED_MPS[name]
        out[name] = f"{SCENARIOS[name]}, calibrated to the paper's MHE (jet {strength:g} m/s)"
        out[name + UNCALIBRATED] = f"{SCENARIOS[name]}, the jet at its nominal speed"
    return out


def wind_field(name: str, seed: int = 0, arena: Arena | None = None) -> WindField:
    """The scenario `name` (or wind file) in `arena` (the paper's by default);
    WindScenarioError if unknown or malformed."""
    if is_wind_file(name):
        return wind_from_file(name.strip(), fan_sites(arena), seed)
    text = name.strip()
    sites = fan_sites(arena)
    if text in CALIBRATED_SPEED_MPS:
        site = sites.headwind if text.startswith("headwind") else sites.crosswind
        return site.jet(CALIBRATED_SPEED_MPS[text], seed)
    if text.endswith(UNCALIBRATED) and text[: -len(UNCALIBRATED)] in CALIBRATED_SPEED_MPS:
        return parse_wind_scenario(text[: -len(UNCALIBRATED)], sites, seed=seed)
    try:
        return parse_wind_scenario(text, sites, seed=seed)
    except WindScenarioError:
        if text.startswith("uniform:"):
            raise
        known = ", ".join(scenarios())
        raise WindScenarioError(f"unknown wind scenario {name!r} (known: {known})") from None


def mean_wind_at(field: WindField, p_ned_m: np.ndarray) -> np.ndarray:
    """The field's steady part (n, 3), NED m/s, at positions (n, 3): the fans' mean jets (no
    turbulence), the uniform winds and the gusts in space; gusts in time are left out. What a
    wind map learned over many flights should come to."""
    p = np.asarray(p_ned_m, dtype=float).reshape(-1, 3)
    if isinstance(field, WindSum):
        return sum((mean_wind_at(part, p) for part in field.parts), np.zeros((len(p), 3)))
    if isinstance(field, FanJet):
        return np.array([field.mean_wind_at(q) for q in p]).reshape(-1, 3)
    if isinstance(field, Gust) and field.time_window_s is not None:
        return np.zeros((len(p), 3))
    return np.array([field.wind_at(q, 0.0) for q in p]).reshape(-1, 3)
