"""The `rgblimp` subcommands, one module each, each with `register(subparsers)`.

These modules are the composition root: they alone (with `station.simulation.lockstep` and
`station.experiments.validation`) may wire the station to the emulated vehicle in `sim_device`.

They are imported on demand (`load`): a run imports only its own command's module, so a
`rgblimp device-emulator` child or `rgblimp keygen` does not wait for the solvers, the
dashboard and SciPy that other commands import (station/cli.py).
"""

from __future__ import annotations

import importlib
from types import ModuleType

COMMANDS: tuple[str, ...] = (
    "fly",
    "keygen",
    "validate_model",
    "estimate_flights",
    "identify",
    "zenoh_router",
    "bench",
    "bench_link",
    "compare",
    "campaign",
    "report",
    "replay",
    "bound",
    "tune",
    "device_emulator",
    "bench_emulator",
    "bench_campaign",
    "bench_abort",
    "bench_dashboard",
    "station",
    "wind_map",
    "wrong_map",
)
"""The modules in `rgblimp --help`'s order; each registers the command of its name with `-`
for `_` (`bench_link`: `rgblimp bench-link`)."""


def module_for(command: str) -> str | None:
    """The module of the subcommand named `command`, or None if there is none."""
    name = command.replace("-", "_")
    return name if "_" not in command and name in COMMANDS else None


def load(name: str) -> ModuleType:
    """The command module `name` (one of COMMANDS), imported now if not yet."""
    return importlib.import_module(f"station.commands.{name}")
