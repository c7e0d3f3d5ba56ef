"""The development bench runs and reports the documented figures (fast back end, short flight)."""

from __future__ import annotations

import json

from station import control_bench


def test_bench_reports_times_and_cost(capsys):
    assert control_bench.main(["--duration", "0.5", "--backends", "fast"]) == 0
    report = json.loads(capsys.readouterr().out)
    fast = report["backends"]["fast"]
    for part in ("mhe", "mpc", "total"):
        s = fast[part]
        assert 0 < s["p50_ms"] <= s["p90_ms"] <= s["p99_ms"] <= s["max_ms"]
        assert s["failures"] == 0
    assert fast["closed_loop_cost"] > 0 and fast["final_abs_y_m"] >= 0
