"""`rgblimp bench --json`: the shape scripts depend on (timings are printed, never asserted)."""

from __future__ import annotations

import json
import subprocess
import sys

STATS_KEYS = {"p50_ms", "p90_ms", "p99_ms", "max_ms", "iterations_mean", "failures"}


def _bench(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "station.cli", "bench", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


def _check_shape(report: dict, backends: list[str]) -> None:
    assert {"reference", "fast", "backends"} <= set(report)
    assert isinstance(report["reference"], str) and isinstance(report["fast"], str)
    assert list(report["backends"]) == backends
    for entry in report["backends"].values():
        for part in ("mhe", "mpc", "total"):
            assert set(entry[part]) >= STATS_KEYS, part
            assert all(isinstance(entry[part][k], int | float) for k in STATS_KEYS)
            s = entry[part]
            assert 0 <= s["p50_ms"] <= s["p90_ms"] <= s["p99_ms"] <= s["max_ms"]
            assert isinstance(s["failures"], int) and s["failures"] >= 0
        assert entry["closed_loop_cost"] > 0
        assert 0 <= entry["final_abs_y_m"] < 2.0


def test_bench_json_quick_shape_with_the_baseline():
    done = _bench("--json", "--quick", "--backends", "pid")
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    _check_shape(report, ["pid"])
    assert report["backends"]["pid"]["flight_s"] == 1.5
    print(json.dumps(report["backends"]["pid"]["total"]))


def test_bench_json_quick_shape_with_the_fast_and_map_back_ends_and_the_baseline():
    # The do-mpc reference is left out here: it takes minutes per flight (see the report).
    done = _bench("--json", "--quick", "--backends", "fast,pid,map")
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    _check_shape(report, ["fast", "pid", "map"])
    # Timings against the same run's fast back end (the machine may be shared).
    ratios = report["ratio_over_fast"]
    assert set(ratios) == {"fast", "pid", "map"} and ratios["fast"]["p99_ms"] == 1.0
    assert ratios["map"]["p50_ms"] > 0 and report["backends"]["map"]["mpc"]["failures"] == 0
    assert report["fast"] == "fast" and report["reference"] == "dompc"
    fast = report["backends"]["fast"]
    # 1.5 s: the MHE on every tick from the release (tick 0) to the one that ends the flight,
    # the MPC from 1 s to the tick before it.
    assert fast["mhe"]["ticks"] == 61 and fast["mpc"]["ticks"] == 20
    assert fast["mhe"]["iterations_mean"] > 0 and fast["mpc"]["iterations_mean"] > 0
    print(json.dumps(fast["total"]))


def test_bench_refuses_unknown_back_ends_and_winds_without_a_traceback():
    done = _bench("--quick", "--backends", "nonsense")
    assert done.returncode == 2
    assert "nonsense" in done.stderr and "Traceback" not in done.stderr
    done = _bench("--quick", "--backends", "pid", "--wind", "gale")
    assert done.returncode == 2
    assert "gale" in done.stderr and "Traceback" not in done.stderr


def test_compare_json_gives_one_row_per_controller_and_wind():
    done = subprocess.run(
        [sys.executable, "-m", "station.cli", "compare", "--json", "--controllers",
         "open-loop,pid", "--winds", "calm,crosswind-1.0", "--time-limit", "4"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    flights = json.loads(done.stdout)["flights"]
    assert [(f["controller"], f["wind"]) for f in flights] == [
        ("open-loop", "calm"), ("open-loop", "crosswind-1.0"),
        ("pid", "calm"), ("pid", "crosswind-1.0"),
    ]  # fmt: skip
    for f in flights:
        assert {"final_y_m", "rmse_y_m", "rmse_psi_deg", "crmse_y_m", "closed_loop_cost"} <= set(
            f["metrics"]
        )
        assert f["exit_reasons"] == ["time-limit"]
