"""The lockstep flights reproduce the frozen traces of tests/traces/current (DESIGN.md ex. 12).

A change that moves a closed-loop number fails here; if the move is intended, regenerate the
traces (`python -m tests.traces.make_traces make tests/traces/current`) and say in the commit
which numbers moved and why (`python -m tests.traces.make_traces compare OLD NEW`).
The baselines are numpy only and reproduce to rounding; the MHE-MPC runs generated C compiled
for the machine (-march=native), so another CPU may round differently and the closed loop then
drifts a little: it is held to the same end, tick count within one and final y within 1 cm.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests.traces.make_traces import CONTROLLERS, WINDS, differences, flight_name, fly, load

CURRENT = Path(__file__).resolve().parents[1] / "traces" / "current"


@pytest.mark.parametrize("controller", CONTROLLERS)
@pytest.mark.parametrize("wind", WINDS)
def test_the_flight_reproduces_its_frozen_trace(controller, wind):
    frozen = load(CURRENT / f"{flight_name(controller, wind)}.npz")
    flown = fly(controller, wind)
    if controller != "mhe-mpc-fast":
        assert not differences(frozen, flown) or _close(frozen, flown), differences(frozen, flown)
        return
    assert str(flown["exit_reason"]) == str(frozen["exit_reason"])
    assert abs(len(flown["t_s"]) - len(frozen["t_s"])) <= 1
    y = [json.loads(str(t["metrics_json"]))["final_y_m"] for t in (frozen, flown)]
    assert abs(y[0] - y[1]) < 0.01, differences(frozen, flown)


def _close(a: dict, b: dict) -> bool:
    return len(a["t_s"]) == len(b["t_s"]) and bool(
        np.allclose(a["x_true"], b["x_true"], atol=1e-9) and np.allclose(a["u"], b["u"], atol=1e-9)
    )


def test_the_comparison_reports_a_changed_flight():
    a = load(CURRENT / f"{flight_name('pid', 'calm')}.npz")
    b = dict(a, u=a["u"] + 1e-3)
    assert any(d.startswith("u first differs at tick 0") for d in differences(a, b))
    assert differences(a, a) == []
