"""`rgblimp bench-dashboard` runs end to end: real flights without and with the dashboard (in its
own process and in the station's) and a headless Chromium page, one JSON document with every
condition's figures (never judged as speed)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

pytest.importorskip("playwright.sync_api")
if not shutil.which("chromium"):
    pytest.skip("chromium missing: apt-get install -y chromium", allow_module_level=True)


def test_bench_dashboard_prints_both_conditions_as_one_json_document():
    done = subprocess.run(
        [sys.executable, "-m", "station.cli", "bench-dashboard", "--json", "--rounds", "1",
         "--duration", "2", "--browsers", "1", "--dashboard-mode", "both"],
        capture_output=True, text=True, timeout=400,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    figures = json.loads(done.stdout)
    for condition in ("plain", "dashboard"):
        assert figures[condition]["flights"] == 1 and figures[condition]["ticks"] > 10
        assert figures[condition]["late_p99_ms"] >= figures[condition]["late_p50_ms"]
    assert figures["late_p99_delta_ms"] == pytest.approx(
        figures["dashboard"]["late_p99_ms"] - figures["plain"]["late_p99_ms"], abs=1e-3
    )
    assert figures["dashboard_thread_cpu_percent"] > 0 and figures["browsers_cpu_percent"] > 0
    assert figures["update_hz"] > 0 and figures["browsers"] == 1
    # Both modes flown in the run; the top level is the first's, the dashboard's own process.
    process, in_process = figures["modes"]["process"], figures["modes"]["in-process"]
    assert figures["dashboard_mode"] == "process" and figures["dashboard"] == process["dashboard"]
    assert in_process["dashboard"]["flights"] == 1 and in_process["dashboard"]["ticks"] > 10
    assert process["dashboard_process_cpu_percent"] > 0 and process["snapshot_send_us"] > 0
    assert process["bridge_thread_cpu_percent"] > 0 and process["viser_threads_cpu_percent"] > 0
    assert in_process["dashboard_process_cpu_percent"] is None  # no such process there
    assert in_process["dashboard_thread_cpu_percent"] > 0


def test_bench_dashboard_refuses_bad_options_in_words():
    done = subprocess.run(
        [sys.executable, "-m", "station.cli", "bench-dashboard", "--browser-nice", "30"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode == 2 and "--browser-nice 30" in done.stderr
    assert "Traceback" not in done.stderr
