"""`rgblimp identify` and `rgblimp estimate-flights` on a few of the shared real flights, on the
station's own flight logs, and on bad input (issue 15). The full runs, on all 30 flights, are in
(docs/experiments.md, Identify a lab's vehicle) and (docs/experiments.md, The estimator on real
flights); these use a subset and a small optimiser budget to stay quick."""

from __future__ import annotations

import contextlib
import io
import json
import shutil
from pathlib import Path

import pytest

from station.cli import main
from station.params.vehicle import load_vehicle

FLIGHTS = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "rgblimp-flights"
SUBSET = ("flight_073.csv", "flight_125.csv", "flight_126.csv", "flight_127.csv", "flight_128.csv")
"""A spiral and one group of four straight flights with identical inputs (gondola at 0.0847 m)."""


def _run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def subset(tmp_path_factory) -> Path:
    if not FLIGHTS.is_dir():
        pytest.skip(f"the recorded flights are not beside the checkout ({FLIGHTS})")
    directory = tmp_path_factory.mktemp("flights")
    for name in SUBSET:
        shutil.copy(FLIGHTS / name, directory / name)
    return directory


@pytest.fixture(scope="module")
def identified(subset, tmp_path_factory):
    out = tmp_path_factory.mktemp("vehicle") / "lab-blimp.toml"
    code, text, err = _run(
        ["identify", str(subset), "--vehicle", "rgblimp", "--out", str(out),
         "--parameters", "yaw_offset,drag", "--max-evaluations", "4", "--json"]
    )  # fmt: skip
    assert code == 0, err
    return out, json.loads(text)


def test_identify_reports_the_fit_and_the_held_out_judgement(identified):
    out, report = identified
    assert report["split"]["held_out"] == ["flight_126.csv", "flight_128.csv"]
    assert set(report["split"]["train"]) == {"flight_073.csv", "flight_125.csv", "flight_127.csv"}
    assert [p["name"] for p in report["parameters"]] == ["yaw_offset", "drag"]
    assert report["fit"]["cost"] < report["fit"]["cost_nominal"]
    assert not report["actuators"]["identified"]  # CSV flights: constant inputs, no commands
    for name in ("all", "train", "held_out"):
        for model in ("nominal", "identified"):
            block = report["summary"][name][model]
            assert block["speed_within"] == block["pitch_within"] == block["n"]
    # The straight flights' turn bias (the nominal model flies them almost straight) shrinks
    # on the training flights and on the held-out flights of the same group.
    for name in ("train", "held_out"):
        s = report["summary"][name]
        assert (
            abs(s["identified"]["straight_turn_bias_dps"])
            < 1.0
            < 2.0
            < abs(s["nominal"]["straight_turn_bias_dps"])
        )
    assert {r["set"] for r in report["flights"]} == {"train", "held-out"}
    assert len(report["groups"]) == 1


def test_the_identified_vehicle_file_loads_and_replays_the_flights(identified, subset):
    # The station flies only the continuum-arm layout (the protocol's setpoint is F, δx, δy), so
    # the original RGBlimp's file is flown by the plant through the recorded flights; the file
    # identified from flight logs below is flown by `rgblimp fly`.
    out, report = identified
    params = load_vehicle(out)
    assert params.name == "lab-blimp"
    fitted = {p["name"]: p["identified"] for p in report["parameters"]}
    assert params.aero.yaw_moment_m[0] == pytest.approx(fitted["yaw_offset"])
    assert params.aero.drag[0] == pytest.approx(fitted["drag"])
    assert params.mass == load_vehicle("rgblimp").mass
    code, text, err = _run(["validate-model", str(subset), "--vehicle", str(out), "--json"])
    assert code == 0, err
    replayed = {f["file"]: f["sim"] for f in json.loads(text)["flights"]}
    for row in report["flights"]:
        assert replayed[row["file"]] == pytest.approx(row["identified"]["sim"])


def test_estimate_flights_reports_wind_and_velocity_without_failures(subset):
    code, text, err = _run(
        ["estimate-flights", str(subset), "--vehicle", "rgblimp", "--limit", "2", "--json"]
    )
    assert code == 0, err
    report = json.loads(text)
    assert [f["file"] for f in report["flights"]] == ["flight_073.csv", "flight_125.csv"]
    for f in report["flights"]:
        assert {"file", "wind_mean_mps", "wind_p95_mps", "velocity_rmse_mps", "failures"} <= set(f)
        assert f["failures"] == 0
        # Still air: the phantom wind is model error, a fraction of the airspeed.
        assert 0 < f["wind_mean_mps"] <= f["wind_p95_mps"] < 0.4
        assert f["velocity_rmse_mps"] < 0.05
    assert report["summary"]["failures"] == 0 and report["summary"]["n"] == 2


def test_identify_reads_the_stations_own_flight_logs(tmp_path):
    truth = tmp_path / "truth"
    truth.mkdir()
    # A lab's vehicle that differs from the file: more sluggish propeller, less drag.
    text = Path(__file__).resolve().parents[2] / "station/params/vehicles/rgblimp-q.toml"
    body = text.read_text(encoding="utf-8")
    body = body.replace("drag = [0.59,", "drag = [0.50,").replace(
        "thrust_time_constant_s = 0.1 ", "thrust_time_constant_s = 0.2 "
    )
    (truth / "lab.toml").write_text(body.replace('name = "rgblimp-q"', 'name = "lab"'))
    logs = tmp_path / "logs"
    logs.mkdir()
    for seed in (1, 2):
        code, _, err = _run(
            ["fly", "--lockstep", "--controller", "pid", "--vehicle", str(truth / "lab.toml"),
             "--seed", str(seed), "--log", str(logs / f"flight_{seed}.mcap"), "--json"]
        )  # fmt: skip
        assert code == 0, err
    out = tmp_path / "identified.toml"
    code, text, err = _run(
        ["identify", str(logs), "--vehicle", "rgblimp-q", "--out", str(out),
         "--parameters", "drag", "--split", "none", "--max-evaluations", "8", "--json"]
    )  # fmt: skip
    assert code == 0, err
    report = json.loads(text)
    assert report["actuators"]["identified"]
    assert report["actuators"]["values"]["thrust_time_constant_s"] == pytest.approx(0.2, rel=0.1)
    assert report["parameters"][0]["identified"] == pytest.approx(0.50, rel=0.05)
    assert load_vehicle(out).actuators.thrust_time_constant_s == pytest.approx(0.2, rel=0.1)
    code, text, err = _run(
        ["fly", "--lockstep", "--controller", "pid", "--vehicle", str(out), "--json"]
    )
    assert code == 0, err
    flight = json.loads(text)
    assert flight["vehicle"] == "identified" and flight["exit_reason"] == "arena-end"


@pytest.mark.parametrize("command", ["identify", "estimate-flights"])
def test_bad_input_exits_2_with_the_reason(tmp_path, command):
    def run(directory: Path, *extra: str) -> tuple[int, str]:
        argv = [command, str(directory), "--vehicle", "rgblimp", *extra]
        if command == "identify" and "--out" not in extra:
            argv += ["--out", str(tmp_path / "v.toml")]
        code, _, err = _run(argv)
        return code, err

    code, err = run(tmp_path / "nowhere")
    assert code == 2 and "no such directory" in err
    empty = tmp_path / "empty"
    empty.mkdir()
    code, err = run(empty)
    assert code == 2 and "no .csv" in err
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "flight_001.csv").write_text("p_1,p_2\n1,2\n", encoding="utf-8")
    code, err = run(bad)
    assert code == 2 and "missing column" in err and "flight_001.csv" in err
    if command == "identify":
        code, err = run(bad, "--out", str(tmp_path / "v.txt"))
        assert code == 2 and ".toml" in err
        code, err = run(bad, "--out", str(tmp_path / "no" / "v.toml"))
        assert code == 2 and "does not exist" in err
