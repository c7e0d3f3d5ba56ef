"""A wrong wind map in lockstep (issue 13): the crosswind-1.0 map flown with the fan off, one
campaign trial, by `mhe-mpc-map` (gated) against `mhe-mpc-track` (no map); and the bench that
measures it (station/experiments/wrong_map.py)."""

from __future__ import annotations

import json
from dataclasses import replace

from station.experiments import campaign, wrong_map
from station.experiments.oracle_map import OracleWindMap
from station.problems.ocp import MapGateSettings

SPEC = campaign.plan(["mhe-mpc-map"], ["calm"], 1, seed=0)[0]


def _final_abs_y(controller: str, wind_map=None, gate: MapGateSettings | None = None) -> float:
    spec = replace(SPEC, controller=controller)
    mpc = campaign._pair(controller, spec.vehicle)[1]
    saved = mpc.gate.settings
    if gate is not None:
        mpc.gate.settings = gate
    try:
        return abs(campaign.fly_spec(spec, wind_map).metrics.final_y_m)
    finally:
        mpc.gate.settings = saved


def test_a_map_of_a_fan_that_is_off_costs_at_most_ten_per_cent():
    wrong = OracleWindMap.of("crosswind-1.0")
    no_map = _final_abs_y("mhe-mpc-track")
    gated = _final_abs_y("mhe-mpc-map", wrong)
    assert gated <= 1.1 * no_map
    # Without the gate the same map steers the vehicle into a crab for the missing jet.
    ungated = _final_abs_y("mhe-mpc-map", wrong, MapGateSettings(window_s=0.0))
    assert ungated > 3 * no_map


def test_the_bench_prints_the_target(capsys):
    args = ["--learn", "1", "--trials", "1", "--seeds", "0", "--jobs", "1", "--json"]
    assert wrong_map.main(args) == 0
    report = json.loads(capsys.readouterr().out)
    rows = {r["wind"]: r for r in report["rows"]}
    assert report["map"] == "learned" and report["learn_flights"] == 1
    calm, right = rows["calm"], rows["crosswind-1.0"]
    assert calm["wrong_map"] and calm["holds"] is (calm["ratio"] <= wrong_map.TOLERANCE)
    assert calm["ratio"] == calm["map_final_abs_y_mean_m"] / calm["track_final_abs_y_mean_m"]
    assert not right["wrong_map"] and right["holds"] is None
    assert len(right["map_final_abs_y_m"]) == len(right["track_final_abs_y_m"]) == 1
