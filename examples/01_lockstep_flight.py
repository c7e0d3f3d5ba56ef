"""Fly the paper's experiment once in lockstep and print how it went.

    python examples/01_lockstep_flight.py [--controller mhe-mpc|pid|open-loop] [--wind NAME]

The same flight core the real-time station runs (station/flight/core.py: estimator, controller,
safety supervisor, end and abort rules) flies the simulated plant in simulated time: a 7 s
flight takes about a second (MHE-MPC; the first run compiles its solvers, about 15 s).
"""

from __future__ import annotations

import argparse

from station.flight import make_pair
from station.params import load_vehicle
from station.simulation import FlightSettings, run_flight


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", default="mhe-mpc")
    parser.add_argument("--wind", default="crosswind-1.0")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    params = load_vehicle("rgblimp-q")
    estimator, controller = make_pair(args.controller, params)
    estimator.setup()  # builds or loads the compiled solvers
    controller.setup()
    result = run_flight(
        params, estimator, controller, FlightSettings(wind=args.wind, seed=args.seed)
    )

    m = result.metrics
    print(f"{args.controller} in {args.wind}: {result.exit_reason} after {m.duration_s:.2f} s")
    print(
        f"final x {m.final_x_m:.2f} m, final y {m.final_y_m:+.3f} m,"
        f" max |psi| {m.max_abs_psi_deg:.1f} deg"
    )
    print(
        f"RMSE y {m.rmse_y_m:.3f} m, RMSE psi {m.rmse_psi_deg:.2f} deg,"
        f" cost {m.closed_loop_cost:.0f}"
    )
    c = result.counters
    print(
        f"setpoints {c['setpoints sent']}, mocap frames {c['mocap frames']}, clamps {c['clamps']},"
        f" vetoes {c['vetoes']}, solver failures {c['controller failures']}"
    )


if __name__ == "__main__":
    main()
