"""The paper's closed-loop comparison in lockstep: each controller in each wind, same seeds.

Every flight is the flight core's (station/simulation/lockstep.py) in the paper's arena; a cell
is the mean of its metrics (station/flight/metrics.py) over seeds 0..trials−1, with each trial's
end. `rgblimp compare` prints it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from station.flight.catalogue import make_pair
from station.params.vehicle import VehicleParams
from station.simulation.lockstep import FlightSettings, run_flight


def compare(
    params: VehicleParams,
    controllers: list[str],
    winds: list[str],
    trials: int,
    time_limit_s: float,
) -> list[dict[str, Any]]:
    """One row per controller and wind: {"controller", "wind", "trials", "metrics" (means),
    "exit_reasons"}."""
    flights = []
    for name in controllers:
        for wind in winds:
            runs = []
            for seed in range(trials):
                estimator, controller = make_pair(name, params)
                estimator.setup()
                controller.setup()
                settings = FlightSettings(wind=wind, seed=seed, time_limit_s=time_limit_s)
                runs.append(run_flight(params, estimator, controller, settings))
            keys = runs[0].metrics.as_dict().keys()
            mean = {k: float(np.mean([r.metrics.as_dict()[k] for r in runs])) for k in keys}
            flights.append(
                {
                    "controller": name,
                    "wind": wind,
                    "trials": trials,
                    "metrics": mean,
                    "exit_reasons": [r.exit_reason for r in runs],
                }
            )
    return flights
