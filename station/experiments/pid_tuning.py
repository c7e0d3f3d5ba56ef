"""How the PID's default gains were found: a coordinate search on the lockstep plant.

`python -m station.experiments.pid_tuning [--rounds N] [--from-defaults]` starts from the hand-tuned
gains `HAND_TUNED` (or from `PidSettings()`) and, gain by gain,
tries ×1.5 and ÷1.5 (and 0 for gains that may vanish), keeping a change when it lowers the sum of
the closed-loop cost (station/flight/metrics.py) over calm, headwind-1.0 and crosswind-1.0 flights
(pose-filter estimator, actuator dynamics, seed 0). It prints the gains it ends with; it writes
nothing. The defaults in station/control/pid.py are the result, rounded.
"""

from __future__ import annotations

import argparse
import dataclasses

from station.control.pid import PidController, PidSettings
from station.estimation.pose_filter import PoseFilterEstimator
from station.params.vehicle import load_vehicle
from station.simulation.lockstep import FlightSettings, run_flight

SCENARIOS = ("calm", "headwind-1.0", "crosswind-1.0")
TUNED = (
    "lateral_kp_rad_per_m", "lateral_ki_rad_per_ms", "lateral_kd_rad_s_per_m", "psi_ref_max_rad",
    "heading_kp", "heading_ki_per_s", "heading_kd_s", "roll_ref_max_rad",
    "delta_y_per_roll_mm_per_rad", "roll_kp_mm_per_rad", "roll_kd_mm_s_per_rad",
    "altitude_kp_mm_per_m", "altitude_ki_mm_per_ms", "altitude_kd_mm_s_per_m",
    "thrust_kp_gf_per_m",
)  # fmt: skip


HAND_TUNED = PidSettings(
    lateral_kp_rad_per_m=0.8, lateral_ki_rad_per_ms=0.15, lateral_kd_rad_s_per_m=1.0,
    psi_ref_max_rad=0.7, heading_kp=0.8, heading_kd_s=0.3, roll_ref_max_rad=0.25,
    delta_y_per_roll_mm_per_rad=120.0, roll_kp_mm_per_rad=60.0, roll_kd_mm_s_per_rad=20.0,
    altitude_kp_mm_per_m=40.0, altitude_ki_mm_per_ms=10.0, altitude_kd_mm_s_per_m=40.0,
    thrust_kp_gf_per_m=5.0,
)  # fmt: skip
"""Where the search started: gains from MODEL.md's static figures and loop-separation rules."""


def score(settings: PidSettings, params=None) -> float:
    """Sum of the closed-loop cost over the tuning scenarios (lower is better)."""
    params = params or load_vehicle("rgblimp-q")
    total = 0.0
    for wind in SCENARIOS:
        estimator, controller = PoseFilterEstimator(), PidController(params, settings)
        estimator.setup()
        controller.setup()
        result = run_flight(params, estimator, controller, FlightSettings(wind=wind))
        total += result.metrics.closed_loop_cost
    return total


def coordinate_search(start: PidSettings, rounds: int = 2) -> tuple[PidSettings, float]:
    params = load_vehicle("rgblimp-q")
    best, best_score = start, score(start, params)
    print(f"start: {best_score:.1f}", flush=True)
    for _ in range(rounds):
        for name in TUNED:
            value = getattr(best, name)
            candidates = [value * 1.5, value / 1.5] if value else [0.05, 0.2]
            if value and "ki" in name:
                candidates.append(0.0)
            for candidate in candidates:
                trial = dataclasses.replace(best, **{name: candidate})
                trial_score = score(trial, params)
                if trial_score < best_score:
                    best, best_score = trial, trial_score
                    print(f"{name} = {candidate:.4g}: {best_score:.1f}", flush=True)
    return best, best_score


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--from-defaults", action="store_true", help="start from PidSettings()")
    args = parser.parse_args()
    start = PidSettings() if args.from_defaults else HAND_TUNED
    best, best_score = coordinate_search(start, args.rounds)
    for name in TUNED:
        print(f"{name} = {getattr(best, name):.4g}")
    print(f"closed-loop cost sum: {best_score:.1f}")


if __name__ == "__main__":
    main()
