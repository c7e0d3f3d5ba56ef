"""A real-time flight and a lockstep flight of the same seed are the same flight (one core).

The real-time one is the README's main job (`rgblimp fly`: the emulator as a child process, the
station over real UDP on 127.0.0.1, the wall clock); the lockstep one flies the same flight core
against the same world in simulated time. Both with their defaults (MHE-MPC).
"""

from __future__ import annotations

import json
import subprocess
import sys

from station.flight.counters import NAMES


def _fly(*args: str) -> dict:
    result = subprocess.run(
        [sys.executable, "-m", "station.cli", "fly", "--json", "--wind", "crosswind-1.0",
         "--seed", "3", *args],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


def test_real_time_and_lockstep_flights_of_one_seed_agree():
    realtime = _fly("--no-dashboard", "--linger", "0")
    lockstep = _fly("--lockstep")
    assert realtime["mode"] == "realtime" and lockstep["mode"] == "lockstep"
    assert realtime["controller"] == lockstep["controller"] == "mhe-mpc"
    assert realtime["exit_reason"] == lockstep["exit_reason"] == "arena-end", realtime["station"]
    y_rt, y_ls = realtime["metrics"]["final_y_m"], lockstep["metrics"]["final_y_m"]
    assert y_ls > 0.3, "the crosswind pushes it off the line"
    assert abs(y_rt - y_ls) < 0.15, (y_rt, y_ls)
    # One report: the same counter names in both, zero where nothing happened.
    rt, ls = realtime["station"]["counters"], lockstep["station"]["counters"]
    assert list(rt) == list(ls) == list(NAMES)
    assert set(realtime["station"]) == set(lockstep["station"])
    for counters in (rt, ls):
        assert counters["aborts"] == 0 and counters["controller failures"] == 0
        assert counters["setpoints sent"] > 250 and counters["mocap frames"] > 400
    assert ls["rejected"] == {} and ls["tick overruns"] == 0
