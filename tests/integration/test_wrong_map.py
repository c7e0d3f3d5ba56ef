"""A wrong wind map in lockstep (issue 13): the crosswind-1.0 map flown with the fan off, one
campaign trial, by `mhe-mpc-map` (gated) against `mhe-mpc-track` (no map); and the bench that
measures it (station/experiments/wrong_map.py)."""

from __future__ import annotations

import json
from dataclasses import replace

from station import cli
from station.experiments import campaign, wrong_map
from station.experiments.oracle_map import OracleWindMap
from station.problems.ocp import MapGateSettings
from tests.integration.cli import ROOT, rgblimp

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
    assert cli.main(["wrong-map", *args]) == 0
    report = json.loads(capsys.readouterr().out)
    rows = {r["wind"]: r for r in report["rows"]}
    assert report["map"] == "learned" and report["learn_flights"] == 1
    calm, right = rows["calm"], rows["crosswind-1.0"]
    assert calm["wrong_map"] and calm["holds"] is (calm["ratio"] <= wrong_map.TOLERANCE)
    assert calm["ratio"] == calm["map_final_abs_y_mean_m"] / calm["track_final_abs_y_mean_m"]
    assert not right["wrong_map"] and right["holds"] is None
    assert len(right["map_final_abs_y_m"]) == len(right["track_final_abs_y_m"]) == 1


def test_rgblimp_wrong_map_flies_a_moved_fan_and_words_bad_input():
    moved = str(ROOT / "examples" / "winds" / "crosswind-1.0-at-x4.5.toml")
    args = ["--oracle", "--trials", "1", "--seeds", "0", "--jobs", "1", "--wind-file", moved]
    run = rgblimp("wrong-map", *args, "--json")
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout)
    assert report["map"] == "oracle" and report["learn_flights"] == 0 and report["seeds"] == [0]
    rows = {r["wind"]: r for r in report["rows"]}
    assert list(rows) == ["calm", "crosswind-1.0-at-x4.5", "crosswind-1.0"]
    for name in ("calm", "crosswind-1.0-at-x4.5"):
        assert rows[name]["wrong_map"]
        assert rows[name]["holds"] is (rows[name]["ratio"] <= wrong_map.TOLERANCE)
    assert rows["crosswind-1.0"]["holds"] is None
    for bad, words in (
        (["--seeds", "a,b"], "--seeds 'a,b': expected non-negative integers"),
        (["--winds", "gale"], "--winds: unknown wind scenario 'gale'"),
        (["--wind-file", "no/such.toml"], "--wind-file: no wind file"),
        (["--trials", "0"], "--trials, --learn and --jobs must be at least 1"),
    ):
        run = rgblimp("wrong-map", *bad)
        assert run.returncode == 2 and words in run.stderr, run.stderr
        assert "Traceback" not in run.stderr
