"""Estimators and controllers by name, so the station and the bench swap them by configuration.

Stable names (the back end is part of the name and overrides `settings.solver.backend`):

| name          | object                                   |
|---------------|------------------------------------------|
| `mhe-fast`    | MHE, real-time iteration (generated C)   |
| `mhe-dompc`   | MHE, do-mpc + IPOPT (the paper's setup)  |
| `mpc-fast`    | MPC, real-time iteration (generated C)   |
| `mpc-dompc`   | MPC, do-mpc + IPOPT (the paper's setup)  |

Settings: `MheSettings` / `MpcSettings` (station.problems.ocp), or None for the paper's defaults;
`load_control_settings(path)` reads both from one TOML file with tables [mhe] and [mpc]
(each with an optional [*.solver] table).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from station.common.errors import UserError
from station.common.lifecycle import Controller, Estimator
from station.common.settings import load_toml
from station.params.vehicle import VehicleParams
from station.problems.ocp import MheSettings, MpcSettings

ESTIMATORS = ("mhe-fast", "mhe-dompc")
CONTROLLERS = ("mpc-fast", "mpc-dompc")


@dataclass(frozen=True)
class ControlSettings:
    """One file for both: [mhe] and [mpc] tables, every key optional (defaults = the paper)."""

    mhe: MheSettings = field(default_factory=MheSettings)
    mpc: MpcSettings = field(default_factory=MpcSettings)


def load_control_settings(path: str | Path) -> ControlSettings:
    return load_toml(ControlSettings, path)


def _with_backend(settings, backend: str):
    return replace(settings, solver=replace(settings.solver, backend=backend))


def make_estimator(
    name: str, params: VehicleParams, settings: MheSettings | None = None
) -> Estimator:
    """A new estimator (call `setup()` before the first `step`)."""
    from station.estimation.mhe import Mhe

    if name not in ESTIMATORS:
        raise UserError(f"unknown estimator {name!r} (known: {', '.join(ESTIMATORS)})")
    backend = name.split("-", 1)[1]
    return Mhe(params, _with_backend(settings or MheSettings(), backend))


def make_controller(
    name: str, params: VehicleParams, settings: MpcSettings | None = None
) -> Controller:
    """A new controller (call `setup()` before the first `step`)."""
    from station.control.mpc import Mpc

    if name not in CONTROLLERS:
        raise UserError(f"unknown controller {name!r} (known: {', '.join(CONTROLLERS)})")
    backend = name.split("-", 1)[1]
    return Mpc(params, _with_backend(settings or MpcSettings(), backend))
