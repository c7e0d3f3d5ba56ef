"""`rgblimp tune --json`: the documented shape, the paper's flight as flown directly, bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from station.flight.catalogue import make_pair
from station.params.vehicle import load_vehicle
from station.simulation.lockstep import FlightSettings, run_flight
from tests.integration.conftest import ROOT


def _tune(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "station.cli", "tune", *args],
        capture_output=True, text=True, timeout=timeout, cwd=ROOT,
    )  # fmt: skip


def test_tune_json_reports_the_papers_flight_and_a_non_dominated_front():
    result = _tune("--json", "--configurations", "3", "--jobs", "2")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["wind"] == "crosswind-1.0" and report["seeds"] == [0]
    assert report["configurations"] == 3 and report["failed"] == 0
    assert report["target"] == {"final_abs_y_m": 0.35, "max_abs_psi_deg": 5.0}
    paper = report["paper"]
    assert paper["index"] == 0 and paper["overrides"] == {} and paper["error"] is None
    # The paper's configuration is the mhe-mpc-fast pair: the same flight, flown here directly.
    params = load_vehicle("rgblimp-q")
    estimator, controller = make_pair("mhe-mpc-fast", params)
    estimator.setup()
    controller.setup()
    flight = run_flight(params, estimator, controller, FlightSettings(wind="crosswind-1.0"))
    assert paper["final_abs_y_m"] == pytest.approx(abs(flight.metrics.final_y_m), abs=1e-9)
    assert paper["max_abs_psi_deg"] == pytest.approx(flight.metrics.max_abs_psi_deg, abs=1e-9)
    front = report["front"]
    assert front and {o["index"] for o in front} <= {0, 1, 2}
    for a in front:
        for b in front:
            assert not (
                b["final_abs_y_m"] < a["final_abs_y_m"]
                and b["max_abs_psi_deg"] < a["max_abs_psi_deg"]
            )
    for o in report["meeting_target"]:
        assert o["final_abs_y_m"] < 0.35 and o["max_abs_psi_deg"] < 5.0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--seeds", "0,x"], "--seeds '0,x'"),
        (["--configurations", "0"], "--configurations must be at least 1"),
        (["--wind", "gale"], "unknown wind scenario 'gale'"),
        (["--vehicle", "nope"], "unknown vehicle 'nope'"),
    ],
)
def test_tune_refuses_bad_arguments_with_a_reason(args, message):
    result = _tune(*args, timeout=60)
    assert result.returncode == 2
    assert message in result.stderr
