"""`rgblimp bench-abort --json`: the figures' shape (values are printed, never judged)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.integration.device_client import ROOT
from tests.integration.test_dashboard_browser import CHROMIUM

pytest.importorskip("playwright.sync_api")
FIGURES = ("click_to_ack_ms", "click_to_drawn_ms", "submit_to_ack_ms", "station_tick_late_ms")


def test_bench_abort_prints_one_json_object_with_its_figures():
    result = subprocess.run(
        [sys.executable, "-m", "station.cli", "bench-abort", "--json", "--trials", "2",
         "--chromium", CHROMIUM],
        capture_output=True, text=True, timeout=180, cwd=ROOT,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    figures = json.loads(result.stdout)
    assert figures["trials"] == 2 and figures["transport"] == "udp"
    for name in FIGURES:
        assert {"p50", "p99", "max"} <= set(figures[name]), name
    for name in FIGURES[:3]:
        assert 0 < figures[name]["p50"] <= figures[name]["max"], (name, figures[name])
    assert figures["targets_ms"] == {"click_to_ack_p99": 100.0, "click_to_drawn_p99": 250.0}
    assert isinstance(figures["met"], bool)


def test_bench_abort_refuses_a_missing_chromium():
    result = subprocess.run(
        [sys.executable, "-m", "station.cli", "bench-abort", "--chromium", "/nonexistent/chromium"],
        capture_output=True, text=True, timeout=60, cwd=ROOT,
    )  # fmt: skip
    assert result.returncode == 2 and "needs Chromium (/nonexistent/chromium missing)" in (
        result.stderr
    )
    assert "Traceback" not in result.stderr
