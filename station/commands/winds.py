"""The one reading of a wind-scenario argument for every command (`--wind`, `--winds`,
`--wind-file`).

A name the command line gives is checked here, worded as a user error naming the option, before
any child process starts or any solver is built; the scenarios themselves are sim_device/wind.py's,
wind files station/simulation/winds.py's (a path ending in .toml, made absolute here so a child
process started elsewhere reads the same file).
"""

from __future__ import annotations

from pathlib import Path

from sim_device.wind import FanJet, WindField, WindScenarioError, WindSum
from station.common.errors import UserError
from station.params.arena import Arena
from station.runtime.snapshot import DrawnFan
from station.simulation.winds import is_wind_file, scenario_label, scenarios, wind_field

HELP = "wind scenario: " + ", ".join(scenarios()) + ", or a wind file F.toml"
FILE_HELP = "a wind file (TOML: uniform winds, fans, gusts; station/simulation/winds.py)"


def check_wind(option: str, name: str) -> str:
    """`name` if it is a wind scenario or a readable wind file (then as an absolute path); else a
    UserError naming `option` and the scenarios."""
    name = name.strip()
    if is_wind_file(name):
        path = Path(name).expanduser()
        if not path.is_file():
            raise UserError(f"{option}: no wind file {name!r}")
        name = str(path.resolve())
    try:
        wind_field(name)
    except WindScenarioError as exc:
        raise UserError(f"{option}: {exc}") from None
    return name


def drawn_fans(wind: str, arena: Arena) -> tuple[DrawnFan, ...]:
    """The fans of a checked wind (a scenario or a wind file) in `arena`, as the dashboard
    draws them: the wind field's own jets, so a file's fans are where they blow."""
    jets = _jets(wind_field(wind, arena=arena))
    label = scenario_label(wind)
    return tuple(
        DrawnFan(
            (float(jet.position_ned_m[0]), float(jet.position_ned_m[1]),
             float(jet.position_ned_m[2])),
            (float(jet.direction_ned[0]), float(jet.direction_ned[1])),
            label if len(jets) == 1 else f"{label} #{i + 1}",
            jet.outlet_half_width_m, jet.spread_rate, jet.slot_height_m,
        )
        for i, jet in enumerate(jets)
    )  # fmt: skip


def _jets(field: WindField) -> list[FanJet]:
    if isinstance(field, FanJet):
        return [field]
    if isinstance(field, WindSum):
        return [jet for part in field.parts for jet in _jets(part)]
    return []


def selected_winds(winds_text: str, wind_files: list[str]) -> list[str]:
    """The winds of a command with `--winds` and a repeatable `--wind-file` (files win)."""
    if wind_files:
        return [check_wind("--wind-file", f) for f in wind_files]
    return check_winds("--winds", winds_text)


def check_winds(option: str, text: str) -> list[str]:
    """The comma-separated scenarios of `text`, each checked."""
    names = [w.strip() for w in text.split(",") if w.strip()]
    if not names:
        raise UserError(f"{option}: give at least one wind scenario")
    return [check_wind(option, name) for name in names]
