"""`rgblimp wind-map fit|show|clear` on lockstep flight logs and `rgblimp campaign --learn`, as a
user runs them (processes, files on disk)."""

from __future__ import annotations

import numpy as np
import pytest

from station.estimation.wind_map import load_wind_map
from tests.integration.test_campaign_cli import _json, _rgblimp


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    """Two lockstep flights in the crosswind jet and one in calm air, logged."""
    out = tmp_path_factory.mktemp("wind-map")
    paths = {}
    for name, wind, seed in (
        ("a", "crosswind-1.0", 0),
        ("b", "crosswind-1.0", 1),
        ("c", "calm", 0),
    ):
        path = out / f"{name}.mcap"
        _json("fly", "--lockstep", "--wind", wind, "--seed", str(seed), "--log", str(path))
        paths[name] = path
    return out, paths


def test_fit_learns_the_jet_and_show_and_clear_report_it(logs):
    out, paths = logs
    wmap = out / "cross.npz"
    fit = _json("wind-map", "fit", str(paths["a"]), str(paths["b"]), "--out", str(wmap),
                "--wind", "crosswind-1.0")  # fmt: skip
    assert [row["samples"] > 100 for row in fit["logs"]] == [True, True]
    assert fit["map"]["flights"] == 2 and fit["map"]["known_cells"] > 100
    # The map knows the jet along the paths it learned from: well inside the jet's 0.8 m/s.
    assert fit["error_steady"]["rms_mps"] < 0.15 and fit["error_steady"]["against"] == "steady"
    assert fit["error_recorded"]["against"] == "recorded"
    assert 0.5 < fit["map"]["max_wind_mps"] < 1.2
    m = load_wind_map(wmap)
    at_jet = m.wind_at(np.array([[3.0, 0.3, -1.2]]))[0]
    assert at_jet[1] > 0.4 and abs(at_jet[0]) < 0.2  # blowing +y (east), NED

    shown = _json("wind-map", "show", str(wmap), "--wind", "crosswind-1.0", "--benchmark")
    assert shown["map"] == fit["map"]
    assert shown["error"]["cells"] == fit["map"]["known_cells"]
    assert shown["benchmark"]["points"] == 40 and shown["benchmark"]["p50_us"] > 0
    # Against calm air the same map is wrong by about the jet's speed.
    calm = _json("wind-map", "show", str(wmap), "--wind", "calm")
    assert calm["error"]["max_mps"] > 0.5 > shown["error"]["rms_mps"]

    update = _json("wind-map", "fit", str(paths["c"]), "--out", str(wmap), "--update")
    assert update["map"]["flights"] == 3
    cleared = _json("wind-map", "clear", str(wmap))
    assert cleared == {"file": str(wmap), "arena": "paper", "flights_cleared": 3}
    after = _json("wind-map", "show", str(wmap))
    assert after["map"]["flights"] == 0 and after["map"]["known_cells"] == 0


def test_a_calm_flight_maps_little_wind(logs):
    out, paths = logs
    fit = _json("wind-map", "fit", str(paths["c"]), "--out", str(out / "calm.npz"),
                "--wind", "calm")  # fmt: skip
    assert fit["map"]["mean_wind_mps"] < 0.15 and fit["error_steady"]["rms_mps"] < 0.15


def test_bad_files_are_worded_errors(logs, tmp_path):
    out, paths = logs
    junk = tmp_path / "junk.npz"
    junk.write_text("this is not a map")
    for args in (
        ("show", str(junk)),
        ("clear", str(junk)),
        ("show", str(tmp_path / "missing.npz")),
        ("fit", str(junk), "--out", str(tmp_path / "m.npz")),
        ("fit", str(paths["a"]), "--out", str(junk), "--update"),
        ("show", str(out / "calm.npz"), "--wind", "crosswind-7"),
    ):
        result = _rgblimp("wind-map", *args)
        assert result.returncode == 2, (args, result.stderr)
        assert "Traceback" not in result.stderr and "rgblimp wind-map: error:" in result.stderr


def test_campaign_learn_reports_the_learning_curve():
    args = ("campaign", "--controllers", "mhe-mpc", "--winds", "crosswind-1.0", "--trials", "3",
            "--jobs", "1", "--no-progress")  # fmt: skip
    learned, plain = _json(*args, "--learn"), _json(*args)
    row, base = learned["rows"][0], plain["rows"][0]
    assert learned["learn"] is True and plain["learn"] is False
    # The paper-form MHE-MPC ignores the map: the same flights, the map only measured.
    assert row["final_y_m"] == base["final_y_m"]
    trials = row["learning"]
    assert [t["trial"] for t in trials] == [0, 1, 2] and [t["map_flights"] for t in trials] == [
        0,
        1,
        2,
    ]
    assert [t["final_y_m"] for t in trials] == row["final_y_m"]
    before = row["map_error_before_mps"]
    assert before[1] < 0.7 * before[0] and before[2] < 0.7 * before[0]  # it learned the jet
    assert all(t["map_samples"] > 100 for t in trials)


def test_fly_gives_the_map_to_mhe_mpc_map_only(logs, tmp_path):
    out, paths = logs
    wmap = tmp_path / "cross.npz"
    _json("wind-map", "fit", str(paths["a"]), str(paths["b"]), "--out", str(wmap))
    fly = ("fly", "--lockstep", "--wind", "crosswind-1.0", "--seed", "2")
    tracks = {
        (name, given): _json(
            *fly, "--controller", name, *(("--wind-map", str(wmap)) if given else ())
        )["track"]
        for name in ("mhe-mpc-map", "mhe-mpc")
        for given in (True, False)
    }
    assert tracks[("mhe-mpc-map", True)] != tracks[("mhe-mpc-map", False)]
    assert tracks[("mhe-mpc", True)] == tracks[("mhe-mpc", False)]  # the paper's MPC ignores it

    elsewhere = load_wind_map(wmap)
    elsewhere.arena = "another-room"
    elsewhere.save(tmp_path / "elsewhere.npz")
    for bad in (tmp_path / "elsewhere.npz", tmp_path / "missing.npz"):
        result = _rgblimp(*fly, "--controller", "mhe-mpc-map", "--wind-map", str(bad))
        assert result.returncode == 2 and "--wind-map" in result.stderr, result.stderr
        assert "Traceback" not in result.stderr


def test_campaign_learn_hands_the_map_to_mhe_mpc_map():
    args = ("campaign", "--controllers", "mhe-mpc-map,mhe-mpc-track", "--winds", "crosswind-1.0",
            "--trials", "2", "--jobs", "1", "--no-progress", "--learn")  # fmt: skip
    rows = {r["controller"]: r for r in _json(*args)["rows"]}
    with_map, without = rows["mhe-mpc-map"]["final_y_m"], rows["mhe-mpc-track"]["final_y_m"]
    assert with_map[0] == without[0]  # the first trial's map is empty: flown as mhe-mpc-track
    assert with_map[1] != without[1]  # the second flies with the first's map
