"""Controllers: the MPC, the cascade PID and the open loop, in the shared lifecycle."""

from __future__ import annotations

from station.control.mpc import Mpc
from station.control.open_loop import OpenLoopController, OpenLoopSettings
from station.control.pid import PidController, PidSettings

__all__ = ["Mpc", "OpenLoopController", "OpenLoopSettings", "PidController", "PidSettings"]
