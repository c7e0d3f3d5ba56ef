"""Track holding in lockstep: the flight core, the plant with actuator lags and mocap noise, a
steady side wind; the track-holding MPC against the paper's heading-regulating one; the
controlled take-off in a quartering wind; the heading's crab limit in the crosswind jet."""

from __future__ import annotations

import math

import numpy as np

from station.experiments.oracle_map import OracleWindMap
from station.flight.catalogue import make_controller, make_pair
from station.params.vehicle import load_vehicle
from station.problems.ocp import MapGateSettings, MpcSettings, track_mpc_settings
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


def _fly_map(settings: FlightSettings, mpc_settings: MpcSettings | None = None):
    """`mhe-mpc-map` (or its MPC with other settings) with the true mean wind as its map (the
    oracle)."""
    estimator, _ = make_pair("mhe-mpc-map", PARAMS)
    controller = make_controller(
        "mpc-fast", PARAMS, mpc_settings or track_mpc_settings(), OracleWindMap.of(settings.wind)
    )
    estimator.setup()
    controller.setup()
    return run_flight(PARAMS, estimator, controller, settings)


def test_a_controlled_take_off_holds_a_quartering_tailwind_the_papers_take_off_does_not():
    # 0.7 m/s towards 45°: during the paper's 1 s take-off the hull turns and drifts, and the
    # tailwind leaves too little of the arena to take it back.
    wind = f"uniform:{0.7 / math.sqrt(2)},{0.7 / math.sqrt(2)},0"
    hold = _fly_map(FlightSettings(wind=wind, seed=0))
    steered = _fly_map(FlightSettings(wind=wind, seed=0, takeoff_mode="controlled"))
    assert not hold.controlled[hold.t_s < 0.99].any() and steered.controlled.all()
    assert steered.exit_reason == hold.exit_reason == "arena-end"
    assert abs(steered.metrics.final_y_m) < 0.3
    assert abs(steered.metrics.final_y_m) < 0.5 * abs(hold.metrics.final_y_m)


def test_the_heading_stays_within_the_crab_limit_in_the_crosswind_jet():
    # The turn into the jet used to be stopped too late (the moving mass lags its command and
    # reverses at 100 mm/s) and swung past the limit; the preset's delay compensation and
    # yaw-rate weight stop it in time.
    # (The map trusted from the release, ungated: the preset's turn is the point here.)
    settings = FlightSettings(wind="crosswind-1.0", seed=3)
    ungated = MapGateSettings(window_s=0.0)
    preset = track_mpc_settings(map_gate=ungated)
    flown = _fly_map(settings, preset)
    assert flown.exit_reason == "arena-end" and abs(flown.metrics.final_y_m) < 0.2
    assert flown.metrics.max_abs_psi_deg <= preset.max_crab_deg
    # With the yaw-rate weight the preset had before its 1.5 s horizon (20, not 30) the heading
    # swings past the limit here.
    lighter = track_mpc_settings(track_yaw_rate_weight=20.0, map_gate=ungated)
    assert _fly_map(settings, lighter).metrics.max_abs_psi_deg > preset.max_crab_deg
