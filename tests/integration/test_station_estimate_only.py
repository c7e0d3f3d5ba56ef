"""`rgblimp station --mocap replay://FILE` as a user runs it: estimate-only, a recorded flight (a
dataset CSV, and an MCAP log of a lockstep flight) streamed at its rate, nothing commanded."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from station.common.flight_csv import load_flight
from station.flight.catalogue import make_pair
from station.params.vehicle import load_vehicle
from station.runtime.flight_log import read_log
from station.simulation.lockstep import FlightSettings, run_flight
from tests.integration.device_client import ROOT

FLIGHTS = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "rgblimp-flights"


def _station(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "station.cli", "station", "--no-dashboard", *args],
        capture_output=True, text=True, timeout=180, cwd=ROOT,
    )  # fmt: skip


def _check_estimate_only(result: subprocess.CompletedProcess, frames: int, log: Path) -> dict:
    assert result.returncode == 0, result.stderr
    assert "estimate-only: no device link, nothing is commanded" in result.stderr
    summary = json.loads(result.stdout)
    assert summary["mode"] == "estimate-only" and summary["problem"] is None
    counters = summary["counters"]
    # Every recorded pose streamed in, the estimator ran on the ticks, nothing was sent.
    assert counters["mocap frames"] == frames, counters
    assert counters["mocap missed"] == 0
    assert summary["estimates"] > 0 and counters["setpoints sent"] == 0
    assert summary["estimate"]["wind_ned_mps"] is not None
    records = read_log(log)
    assert len(records["/mocap"]) == frames
    assert len(records["/estimate"]) == summary["estimates"]
    assert records["/command"] == [] and records["/telemetry"] == []
    return summary


def test_a_csv_flight_replays_into_an_estimate_only_station(tmp_path):
    path = FLIGHTS / "flight_121.csv"
    log = tmp_path / "replayed.mcap"
    result = _station("--mocap", f"replay://{path}?speed=4", "--json", "--log", str(log),
                      "--controller", "pid")  # fmt: skip
    summary = _check_estimate_only(result, len(load_flight(path).states), log)
    # The last pose the station saw is the CSV's last (NED, as recorded).
    last = load_flight(path).states[-1, :6]
    assert summary["pose_ned"] == pytest.approx(list(last), abs=1e-6)
    # 551 records at 240 Hz is 2.3 s of replay: at 40 Hz that many ticks ran the estimator.
    assert 0.7 * 551 / 240 * 40 <= summary["estimates"] <= 1.3 * 551 / 240 * 40 + 5


def test_a_csv_flights_recorded_thrusts_feed_the_estimator_of_its_own_vehicle(tmp_path):
    """flight_121 was flown by the original RGBlimp (two propellers, a gondola): with
    --vehicle rgblimp the MHE knows what acted and sees little wind in the still air (median
    about 0.06 m/s; 0.9 m/s when told nothing acted); with the arm vehicle the layouts differ and it
    says so."""
    path = FLIGHTS / "flight_121.csv"
    log = tmp_path / "replayed.mcap"
    result = _station("--mocap", f"replay://{path}", "--json", "--log", str(log),
                      "--vehicle", "rgblimp")  # fmt: skip
    summary = _check_estimate_only(result, len(load_flight(path).states), log)
    assert summary["counters"]["recorded inputs"] == summary["estimates"]
    winds = np.array([r["wind_ned_mps"] for r in read_log(log)["/estimate"]])
    late = np.linalg.norm(winds[len(winds) // 2 :], axis=1)
    # The median: a tick starved by a loaded machine sees poses bunched up, a spike of wind.
    assert np.median(late) < 0.2, late
    other = tmp_path / "arm.mcap"
    result = _station("--mocap", f"replay://{path}?speed=4", "--json", "--log", str(other))
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["counters"]["recorded inputs"] == 0
    events = [e["text"] for e in read_log(other)["/events"]]
    assert any("the recording's inputs are the gondola's" in e for e in events), events


def test_an_mcap_flight_log_replays_into_an_estimate_only_station(tmp_path):
    params = load_vehicle("rgblimp-q")
    estimator, controller = make_pair("pid", params)
    estimator.setup()
    controller.setup()
    flown = tmp_path / "flown.mcap"
    run_flight(params, estimator, controller, FlightSettings(time_limit_s=3.0), log_path=flown)
    mocap = read_log(flown)["/mocap"]
    replayed = tmp_path / "replayed.mcap"
    result = _station("--mocap", f"replay://{flown}?speed=2", "--json", "--log", str(replayed),
                      "--estimate-only", "--controller", "mhe-mpc")  # fmt: skip
    summary = _check_estimate_only(result, len(mocap), replayed)
    assert summary["estimator"] == "Mhe"
    # What acted came from the log's commands on every estimator tick.
    assert summary["counters"]["recorded inputs"] == summary["estimates"]
    again = read_log(replayed)["/mocap"]
    assert [r["frame_number"] for r in again] == [r["frame_number"] for r in mocap]
    assert again[-1]["pose_ned"] == pytest.approx(mocap[-1]["pose_ned"], abs=1e-9)


def test_estimate_only_refuses_a_device_and_auto():
    result = _station("--mocap", "replay://x.csv", "--estimate-only", "--device", "udp://1.2.3.4:5")
    assert result.returncode == 2 and "estimate-only opens no device link" in result.stderr
    result = _station("--mocap", f"replay://{FLIGHTS / 'flight_121.csv'}", "--auto")
    assert result.returncode == 2 and "--auto: nothing is flown" in result.stderr
    result = _station("--mocap", "udp://127.0.0.1:0", "--device", "udp://127.0.0.1:9")
    assert result.returncode == 2 and "--key FILE" in result.stderr
