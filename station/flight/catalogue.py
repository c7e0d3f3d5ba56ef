"""Named estimator + controller pairs, so runners and commands build flights by configuration.

| name | estimator | controller |
|---|---|---|
| `open-loop` | pose filter (station/estimation/pose_filter.py) | the paper's open loop, F = 10 gf,
δ = 0 |
| `pid` | pose filter | the cascade PID (station/control/pid.py) |
| `mhe-mpc-fast` | `mhe-fast` | `mpc-fast` (station/flight/registry.py, the paper's settings) |
| `mhe-mpc-dompc` | `mhe-dompc` (do-mpc + IPOPT) | `mpc-dompc` |
| `mhe-mpc-fast-lqr` | `mhe-fast` | `mpc-fast` with `station.problems.ocp.LQR_PRESET` (holds
altitude) |
| `mhe-mpc-dompc-lqr` | `mhe-dompc` | `mpc-dompc` with `station.problems.ocp.LQR_PRESET` |

The baselines do not use the wind, so they get the pose filter (pose as measured, rates from a
windowed fit, wind estimate zero) rather than the MHE. Pairs are built but not set up: call
`setup()` on both (that is where solvers are compiled or loaded from the cache).
"""

from __future__ import annotations

from typing import Any

from station.common.errors import UserError
from station.common.lifecycle import Controller, Estimator
from station.params.vehicle import VehicleParams

PAIRS = (
    "open-loop",
    "pid",
    "mhe-mpc-fast",
    "mhe-mpc-dompc",
    "mhe-mpc-fast-lqr",
    "mhe-mpc-dompc-lqr",
)


def make_pair(name: str, params: VehicleParams) -> tuple[Estimator, Controller]:
    """The estimator and controller called `name` (see the module docstring), not yet set up."""
    if name in ("open-loop", "pid"):
        from station.control.open_loop import OpenLoopController
        from station.control.pid import PidController
        from station.estimation.pose_filter import PoseFilterEstimator

        controller: Any = (
            OpenLoopController(params) if name == "open-loop" else PidController(params)
        )
        return PoseFilterEstimator(), controller
    if name in PAIRS[2:]:
        from station.flight.registry import make_controller, make_estimator
        from station.problems.ocp import lqr_mpc_settings

        backend, _, preset = name.removeprefix("mhe-mpc-").partition("-")
        settings = lqr_mpc_settings() if preset == "lqr" else None
        return (
            make_estimator(f"mhe-{backend}", params),
            make_controller(f"mpc-{backend}", params, settings),
        )
    raise UserError(f"unknown controller {name!r} (known: {', '.join(PAIRS)})")
