"""The plant against the 30 real RGBlimp flights (ABNODE), through `rgblimp validate-model`.

Targets (issue 2): speed within 15 %, pitch within 2°, turn rate within max(20 %, 2°/s). Speed
and pitch hold on all 30 flights and all three on the 10 spirals. On the straight flights
(121-140, equal thrusts) the real vehicle drifts into a turn of up to 7°/s late in the flight,
with a sideslip and roll the symmetric model does not produce; the model flies them nearly
straight, so the turn-rate target is met on only some of them. The plant's accelerations equal
the ABNODE model's own (columns vb_dot_sim, wb_dot_sim, checked below), so the miss is the
identified model's, not a convention error here. This test asserts what holds and keeps the
count from getting worse.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
from pathlib import Path

import numpy as np
import pytest

from sim_device.dynamics import derivatives
from station.cli import main
from station.experiments.validation import load_flight
from station.params.vehicle import load_vehicle

FLIGHTS = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "rgblimp-flights"


@pytest.fixture(scope="module")
def report():
    if not FLIGHTS.is_dir():
        pytest.skip(f"the recorded flights are not beside the checkout ({FLIGHTS})")
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["validate-model", str(FLIGHTS), "--vehicle", "rgblimp", "--json"])
    assert code == 0
    return json.loads(out.getvalue())


def _spiral(flight):
    return int(flight["file"].split("_")[1].split(".")[0]) < 121


def test_all_thirty_flights_are_replayed(report):
    assert report["summary"]["n"] == len(report["flights"]) == 30
    assert sum(map(_spiral, report["flights"])) == 10


def test_speed_and_pitch_meet_their_targets_on_every_flight(report):
    summary = report["summary"]
    assert summary["within"]["speed"] == 30
    assert summary["within"]["pitch"] == 30
    assert summary["max_abs_error"]["speed_rel"] < 0.15
    assert summary["max_abs_error"]["pitch_deg"] < 2.0


def test_spirals_meet_every_target(report):
    for flight in filter(_spiral, report["flights"]):
        assert all(flight["within"].values()), flight
        assert flight["sim"]["turn_rate_dps"] < -35.0  # a real spiral, not a trivial pass


def test_straight_flights_fly_straight_in_the_model(report):
    straight = [f for f in report["flights"] if not _spiral(f)]
    assert all(abs(f["sim"]["turn_rate_dps"]) < 2.5 for f in straight)
    # The recorded turns the model misses: met on at least 6 of the 20 straight flights today.
    assert sum(f["within"]["turn_rate"] for f in straight) >= 6


def test_sample_interval_is_consistent_with_60_hz(report):
    for flight in report["flights"]:
        # Straight flights give 16.66 ms; the spirals 16.8-16.9 ms: a rate ~1 % below 60 Hz or
        # recorded velocities ~1 % low; the replay uses 60 Hz.
        assert flight["sample_interval_s"] == pytest.approx(1 / 60, rel=0.015)


def test_plant_accelerations_match_abnode_model_columns():
    """The files carry ABNODE's own model accelerations (vb_dot_sim, wb_dot_sim) at each sample:
    the plant's independent implementation reproduces them, which pins every convention."""
    if not FLIGHTS.is_dir():
        pytest.skip(f"the recorded flights are not beside the checkout ({FLIGHTS})")
    params = load_vehicle("rgblimp")
    columns = [f"{name}_{i}" for name in ("vb_dot_sim", "wb_dot_sim") for i in (1, 2, 3)]
    worst = 0.0
    for path in sorted(FLIGHTS.glob("*.csv")):
        flight = load_flight(path)
        with path.open() as handle:
            rows = list(csv.DictReader(handle))
        for k in range(0, len(rows), 25):
            expected = np.array([float(rows[k][c]) for c in columns])
            xdot = derivatives(params, flight.states[k], flight.inputs[k], np.zeros(3))
            worst = max(worst, float(np.max(np.abs(xdot[6:] - expected))))
    print(f"largest difference from ABNODE's model accelerations: {worst:.2e} (m/s², rad/s²)")
    assert worst < 2e-4
