"""Plug in your own controller and fly it beside the PID, through the station's flight core.

    python examples/02_own_controller.py [--wind NAME]

A controller is any object with `setup()` and `step(estimate, t_s) -> ControlOutput`
(station/common/lifecycle.py). The flight core calls it each 25 ms tick after the take-off and
passes its command through the safety supervisor (limits, vetoes), exactly as the real-time
station does, so what you fly here is what you would fly in the arena.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from firmware_protocol.state import EAST, YAW, YAW_RATE
from station.common import ControlOutput, SolveStats, StateEstimate
from station.estimation import PoseFilterEstimator
from station.flight import make_pair
from station.params import VehicleParams, arm_command_si, load_vehicle
from station.simulation import FlightSettings, run_flight


class HeadingHold:
    """Steer back to the line y = 0 with the moving mass's δy; constant thrust, δx trimmed.

    δy > 0 rolls the blimp right, and roll turns it right (MODEL.md), so a heading error is
    corrected with δy, and a lateral offset asks for a heading towards the line.
    """

    def __init__(self, params: VehicleParams) -> None:
        self.params = params

    def setup(self) -> None:
        """Nothing to build (a solver-based controller would compile or load it here)."""

    def step(self, estimate: StateEstimate, t_s: float) -> ControlOutput:
        x = estimate.x
        psi_ref = -max(-0.3, min(0.3, 0.4 * x[EAST]))  # rad: head back to the line
        heading_error = math.remainder(psi_ref - x[YAW], 2 * math.pi)
        delta_y_mm = 40.0 * heading_error - 20.0 * x[YAW_RATE]
        # The supervisor clamps to the vehicle's limits (±45 mm) and counts each clamp.
        return ControlOutput(arm_command_si(10.0, 14.0, delta_y_mm), SolveStats())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--wind", default="crosswind-0.5")
    args = parser.parse_args()
    params = load_vehicle("rgblimp-q")
    flights = {
        "heading-hold (yours)": (PoseFilterEstimator(), HeadingHold(params)),
        "pid": make_pair("pid", params),
    }
    for name, (estimator, controller) in flights.items():
        estimator.setup()
        controller.setup()
        result = run_flight(params, estimator, controller, FlightSettings(wind=args.wind))
        m = result.metrics
        controlled = result.u[result.controlled]
        print(
            f"{name:22s} {result.exit_reason:13s} final y {m.final_y_m:+.3f} m,"
            f" max |psi| {m.max_abs_psi_deg:5.1f} deg, cost {m.closed_loop_cost:6.0f},"
            f" clamps {result.counters['clamps']},"
            f" mean |delta_y| {np.abs(controlled[:, 2]).mean() * 1e3:.1f} mm"
        )


if __name__ == "__main__":
    main()
