"""`rgblimp bench-emulator --json`: the figures' shape (values are printed, never judged)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.integration.device_client import ROOT

KEYS = {
    "transport", "duration_s", "cpu_percent", "idle_cpu_percent", "telemetry_hz", "setpoints_hz",
    "mocap_hz", "watchdog_timeouts", "setpoint_accepted_fraction", "worst_event_lag_ms",
    "calibration_ms",
}  # fmt: skip


@pytest.mark.parametrize("transport", ["udp", "zenoh"])
def test_bench_emulator_prints_one_json_object_with_its_figures(transport):
    result = subprocess.run(
        [sys.executable, "-m", "station.cli", "bench-emulator", "--json",
         "--duration", "1", "--idle", "0.3", "--transport", transport],
        capture_output=True, text=True, timeout=90, cwd=ROOT,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    figures = json.loads(result.stdout)
    assert set(figures) == KEYS and figures["transport"] == transport
    assert figures["telemetry_hz"] > 0 and figures["setpoints_hz"] > 0
    assert 0 < figures["setpoint_accepted_fraction"] <= 1
    assert figures["cpu_percent"] > 0
