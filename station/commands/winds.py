"""The one reading of a wind-scenario argument for every command (`--wind`, `--winds`).

A name the command line gives is checked here, worded as a user error naming the option, before
any child process starts or any solver is built; the scenarios themselves are sim_device/wind.py's.
"""

from __future__ import annotations

from sim_device.wind import SCENARIOS, WindScenarioError
from station.common.errors import UserError
from station.simulation.winds import wind_field

HELP = "wind scenario: " + ", ".join(SCENARIOS)


def check_wind(option: str, name: str) -> str:
    """`name` if it is a wind scenario; else a UserError naming `option` and the scenarios."""
    try:
        wind_field(name)
    except WindScenarioError as exc:
        raise UserError(f"{option}: {exc}") from None
    return name


def check_winds(option: str, text: str) -> list[str]:
    """The comma-separated scenarios of `text`, each checked."""
    names = [w.strip() for w in text.split(",") if w.strip()]
    if not names:
        raise UserError(f"{option}: give at least one wind scenario")
    return [check_wind(option, name) for name in names]
