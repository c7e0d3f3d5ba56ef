"""The paper's open-loop baseline as a Controller: constant thrust, moving mass at neutral.

F = 10 gf, δx = δy = 0 (paper §V), whatever the estimate says. It still follows the shared
lifecycle (station/common/lifecycle.py) so the station and the lockstep runner swap it for the MPC
or the PID by configuration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from station.common.lifecycle import ControlOutput, SolveStats, StateEstimate
from station.params.vehicle import VehicleParams, arm_command_si


@dataclass(frozen=True)
class OpenLoopSettings:
    thrust_gf: float = 10.0
    delta_x_mm: float = 0.0
    delta_y_mm: float = 0.0


class OpenLoopController:
    """Controller protocol; the command is the settings' constant, clamped to the input bounds."""

    def __init__(self, params: VehicleParams, settings: OpenLoopSettings | None = None):
        self.params = params
        self.settings = settings or OpenLoopSettings()
        if params.arm is None:
            raise ValueError("the open-loop baseline is defined for the continuum-arm vehicle")
        lower, upper = params.input_bounds_si()
        s = self.settings
        u = arm_command_si(s.thrust_gf, s.delta_x_mm, s.delta_y_mm)
        self._u = np.clip(u, lower, upper)

    def setup(self) -> None:
        """Nothing to build."""

    def step(self, estimate: StateEstimate, t_s: float) -> ControlOutput:
        return ControlOutput(u=self._u.copy(), stats=SolveStats())
