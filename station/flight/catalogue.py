"""The one catalogue of controllers: every name a command, the dashboard or a script accepts.

| name | estimator | controller |
|---|---|---|
| `mhe-mpc` | the same as `mhe-mpc-fast` (the name the station's commands default to) | |
| `pid` | pose filter (station/estimation/pose_filter.py) | the cascade PID (control/pid.py) |
| `open-loop` | pose filter | the paper's open loop, F = 10 gf, δ = 0 |
| `mhe-mpc-fast` | MHE, real-time iteration (generated C) | MPC, the same back end |
| `mhe-mpc-dompc` | MHE, do-mpc + IPOPT (the paper's setup) | MPC, the same back end |
| `mhe-mpc-fast-lqr` | as mhe-mpc-fast | MPC with `station.problems.ocp.LQR_PRESET` |
| `mhe-mpc-dompc-lqr` | as mhe-mpc-dompc | MPC with `station.problems.ocp.LQR_PRESET` |
| `mhe-mpc-track` | as mhe-mpc-fast | MPC with `station.problems.ocp.TRACK_PRESET` (a) |
| `mhe-mpc-map` | as mhe-mpc-fast | as mhe-mpc-track, with the wind map along its path (b) |

(a) the "track" objective: holds the line y = 0 and the altitude, the heading crabbing into the
wind (within `max_crab_deg`) under line-of-sight guidance, over a 1.5 s horizon.
(b) the wind of each stage is the map's at the predicted position plus the MHE's residual
(station/control/mpc.py), weighted by the map's gain, which the map earns in each flight when
the MHE sees the wind change where the map says (station/control/map_gate.py); without a map,
or with a map the MHE does not confirm, it flies exactly as `mhe-mpc-track`.

The baselines do not use the wind, so they get the pose filter (pose as measured, rates from a
windowed fit, wind estimate zero) rather than the MHE. The MHE and MPC alone are built by their
back-end names (`make_estimator("mhe-fast")`, `make_controller("mpc-dompc", settings=...)`),
with settings from a TOML file of [mhe] and [mpc] tables (`load_control_settings`). Pairs are
built but not set up: call `setup()` on both (that is where solvers are compiled or loaded from
the cache; `needs_build` says whether that may take seconds).

`make_pair(name, params, wind_map=...)` hands a map of the arena's wind (a
`station.common.lifecycle.WindField`, e.g. station/estimation/wind_map.py's) to the MPC of
`mhe-mpc-map`; the other pairs ignore it, and `mhe-mpc-map` without one (None) flies exactly as
`mhe-mpc-track` (the MHE's wind held over the horizon).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TypeGuard, get_args

from station.common.errors import UserError
from station.common.lifecycle import Controller, Estimator, WindField
from station.common.settings import load_toml
from station.params.vehicle import VehicleParams
from station.problems.ocp import Backend, MheSettings, MpcSettings, SolverSettings

ALIASES = {"mhe-mpc": "mhe-mpc-fast"}
PAIRS = (
    "open-loop",
    "pid",
    "mhe-mpc-fast",
    "mhe-mpc-dompc",
    "mhe-mpc-fast-lqr",
    "mhe-mpc-dompc-lqr",
    "mhe-mpc-track",
    "mhe-mpc-map",
)
_MPC_PAIRS = {
    "mhe-mpc-fast": ("fast", ""),
    "mhe-mpc-dompc": ("dompc", ""),
    "mhe-mpc-fast-lqr": ("fast", "lqr"),
    "mhe-mpc-dompc-lqr": ("dompc", "lqr"),
    "mhe-mpc-track": ("fast", "track"),
    "mhe-mpc-map": ("fast", "track"),
}
"""The MHE-MPC pairs: (solver back end, MPC preset)."""
MAP_PAIRS = ("mhe-mpc-map",)
"""The pairs whose MPC predicts with the wind map given to `make_pair`."""
NAMES = (*ALIASES, *PAIRS)
"""Every controller name accepted anywhere."""
OPERATOR_CHOICES = ("mhe-mpc", "pid", "open-loop")
"""The short list the dashboard offers."""
DEFAULT = "mhe-mpc"
BASELINE = "pid"
"""What flies where MHE-MPC cannot (no C compiler for its generated solvers)."""
BACKENDS = {
    "fast": "mhe-mpc-fast",
    "dompc": "mhe-mpc-dompc",
    "pid": "pid",
    "track": "mhe-mpc-track",
    "map": "mhe-mpc-map",
}
"""`rgblimp bench --backends`: a back end's name and the pair it flies ("map" with the
flight's true mean wind as its map: station/experiments/oracle_map.py)."""
ESTIMATORS = ("mhe-fast", "mhe-dompc")
CONTROLLERS = ("mpc-fast", "mpc-dompc")


@dataclass(frozen=True)
class ControlSettings:
    """One file for both: [mhe] and [mpc] tables, every key optional (defaults = the paper)."""

    mhe: MheSettings = field(default_factory=MheSettings)
    mpc: MpcSettings = field(default_factory=MpcSettings)


def load_control_settings(path: str | Path) -> ControlSettings:
    return load_toml(ControlSettings, path)


def parse_names(text: str, option: str) -> list[str]:
    """The comma-separated controller names of a command-line option, each checked; UserError
    naming `option` and the known names otherwise."""
    names = [t.strip() for t in text.split(",") if t.strip()]
    if not names:
        raise UserError(f"{option}: give at least one name")
    for name in names:
        if name not in NAMES:
            raise UserError(f"{option}: unknown {name!r} (known: {', '.join(NAMES)})")
    return names


def canonical(name: str) -> str:
    """The pair a name stands for (an alias resolved); UserError listing the names if unknown."""
    pair = ALIASES.get(name, name)
    if pair not in PAIRS:
        raise UserError(f"unknown controller {name!r} (known: {', '.join(NAMES)})")
    return pair


def needs_build(name: str) -> bool:
    """Whether setting the pair up compiles generated C (seconds on a first run)."""
    pair = canonical(name)
    return _MPC_PAIRS.get(pair, ("", ""))[0] == "fast"


def make_pair(
    name: str, params: VehicleParams, wind_map: WindField | None = None
) -> tuple[Estimator, Controller]:
    """The estimator and controller called `name` (see the module docstring), not yet set up;
    `wind_map` is flown by the pairs of `MAP_PAIRS`, ignored by the others."""
    pair = canonical(name)
    if pair in ("open-loop", "pid"):
        from station.control.open_loop import OpenLoopController
        from station.control.pid import PidController
        from station.estimation.pose_filter import PoseFilterEstimator

        controller: Any = (
            OpenLoopController(params) if pair == "open-loop" else PidController(params)
        )
        return PoseFilterEstimator(), controller
    from station.problems.ocp import lqr_mpc_settings, track_mpc_settings

    backend, preset = _MPC_PAIRS[pair]
    settings = {"lqr": lqr_mpc_settings, "track": track_mpc_settings}.get(preset, lambda: None)()
    return (
        make_estimator(f"mhe-{backend}", params),
        make_controller(
            f"mpc-{backend}", params, settings, wind_map if pair in MAP_PAIRS else None
        ),
    )


def _is_backend(name: str) -> TypeGuard[Backend]:
    return name in get_args(Backend)


def _with_backend(solver: SolverSettings, backend: str) -> SolverSettings:
    if not _is_backend(backend):
        raise ValueError(f"unknown solver back end {backend!r} (known: {get_args(Backend)})")
    return replace(solver, backend=backend)


def make_estimator(
    name: str, params: VehicleParams, settings: MheSettings | None = None
) -> Estimator:
    """A new MHE by back-end name (the name's back end overrides `settings.solver.backend`)."""
    from station.estimation.mhe import Mhe

    if name not in ESTIMATORS:
        raise UserError(f"unknown estimator {name!r} (known: {', '.join(ESTIMATORS)})")
    s = settings or MheSettings()
    return Mhe(params, replace(s, solver=_with_backend(s.solver, name.split("-", 1)[1])))


def make_controller(
    name: str,
    params: VehicleParams,
    settings: MpcSettings | None = None,
    wind_map: WindField | None = None,
) -> Controller:
    """A new MPC by back-end name (the name's back end overrides `settings.solver.backend`),
    predicting with `wind_map` if given."""
    from station.control.mpc import Mpc

    if name not in CONTROLLERS:
        raise UserError(f"unknown controller {name!r} (known: {', '.join(CONTROLLERS)})")
    s = settings or MpcSettings()
    solver = _with_backend(s.solver, name.split("-", 1)[1])
    return Mpc(params, replace(s, solver=solver), wind_map)


def default_name() -> tuple[str, str]:
    """DEFAULT where its solvers can be built (a C compiler is installed), else BASELINE; and
    why, in words, when it is the baseline."""
    from station.model.codegen import CodegenError, compiler

    try:
        compiler()
    except CodegenError as exc:
        return BASELINE, f"{exc}; flying the PID instead of MHE-MPC"
    return DEFAULT, ""
