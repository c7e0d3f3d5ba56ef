"""The simulated wind of a scenario name in an arena: the arena file's fans, sim_device's jets.

sim_device/wind.py models the winds but cannot read the station's files; this composition-root
module gives it the arena's fan sites (station/params/arena.py), so a scenario's fans stand
where the arena file says for the lockstep flights, the device emulator and the bound alike.
"""

from __future__ import annotations

from sim_device.wind import FanSite, FanSites, WindField, parse_wind_scenario
from station.params.arena import Arena, Fan, paper_arena


def _site(fan: Fan) -> FanSite:
    return FanSite(fan.position_ned_m, fan.direction)


def fan_sites(arena: Arena | None = None) -> FanSites:
    a = arena or paper_arena()
    return FanSites(headwind=_site(a.fans.headwind), crosswind=_site(a.fans.crosswind))


def wind_field(name: str, seed: int = 0, arena: Arena | None = None) -> WindField:
    """The scenario `name` in `arena` (the paper's by default); WindScenarioError if unknown."""
    return parse_wind_scenario(name, fan_sites(arena), seed=seed)
