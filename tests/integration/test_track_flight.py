"""Track holding in lockstep: the flight core, the plant with actuator lags and mocap noise, a
steady side wind; the track-holding MPC against the paper's heading-regulating one."""

from __future__ import annotations

import numpy as np

from station.flight.catalogue import make_pair
from station.params.vehicle import load_vehicle
from station.simulation.lockstep import FlightSettings, run_flight

PARAMS = load_vehicle("rgblimp-q")


def _fly(name: str, wind: str):
    estimator, controller = make_pair(name, PARAMS)
    estimator.setup()
    controller.setup()
    return run_flight(PARAMS, estimator, controller, FlightSettings(wind=wind, seed=3))


def test_track_mode_holds_the_line_where_heading_mode_drifts():
    wind = "uniform:0,-0.4,0"
    track, heading = _fly("mhe-mpc-track", wind), _fly("mhe-mpc", wind)
    assert track.exit_reason == "arena-end"
    assert abs(track.metrics.final_y_m) < 0.2
    assert abs(track.metrics.final_y_m) < 0.5 * abs(heading.metrics.final_y_m)
    # It crabs into the wind (nose to +y, the wind blowing to −y) and holds the altitude.
    late = track.t_s > track.t_s[-1] - 1.0
    assert np.all(track.x_true[late, 5] > np.radians(5.0))
    assert abs(-track.x_true[-1, 2] - 1.5) < 0.15
