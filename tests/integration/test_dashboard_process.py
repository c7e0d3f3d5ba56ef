"""The dashboard in a process of its own (ui/dashboard_process.py) on a real station against the
emulator process: the child serves the station's snapshots and stops with the station; the
station flies on, saying so, when the child is killed; a stopped or killed `rgblimp fly` leaves
no dashboard process (no orphan), and under `--rt-priority` the child is not real-time.
Timeouts are generous (2 shared cores; not speed assertions).
"""

from __future__ import annotations

import contextlib
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from station.flight.catalogue import OPERATOR_CHOICES
from station.runtime.flight_state import Intent, IntentKind
from tests.integration.station_fixtures import live_station, wait_for
from tests.integration.test_station_cli import _children, _running

MARKER = "ui.dashboard_child"


def _gone(pid: int, timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while _running(pid, MARKER):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


def test_the_child_serves_the_station_s_snapshots_and_stops_with_the_station():
    """(The page's intents crossing to the runtime: tests/integration/test_dashboard_browser.py,
    test_dashboard_controls.py, on this same DashboardProcess.)"""
    from ui.dashboard_process import DashboardProcess

    with live_station(mocap_flows=False) as (runtime, _vehicle):
        dashboard = DashboardProcess(runtime, port=0, controllers=OPERATOR_CHOICES)
        dashboard.start()
        try:
            pid = dashboard.pid
            assert pid is not None and pid != os.getpid() and _running(pid, MARKER)
            assert pid in _children(os.getpid())
            wait_for(runtime, lambda s: s.state == "CONNECTED", what="CONNECTED")
            time.sleep(1.0)
            report = dashboard.refresh()
            assert report.updates > 0 and report.process_cpu_s > 0, report
            assert dashboard.sends > 0 and dashboard.bridge_cpu_s > 0
        finally:
            dashboard.stop()
        assert not dashboard.alive and _gone(pid, 1.0), "stopped with the station"
        assert dashboard.died is None, "a stop is not a death"
        assert dashboard.update_errors == 0, dashboard.last_update_error
        assert runtime.snapshot().counters["dashboard deaths"] == 0


def test_the_station_flies_on_and_says_so_when_the_dashboard_process_is_killed():
    from ui.dashboard_process import DashboardProcess

    said: list[str] = []
    with live_station() as (runtime, _vehicle):
        dashboard = DashboardProcess(runtime, port=0, say=said.append)
        dashboard.start()
        try:
            wait_for(runtime, lambda s: s.state == "READY", timeout=20, what="READY")
            runtime.submit(Intent(IntentKind.ARM))
            wait_for(runtime, lambda s: s.state == "ARMED", timeout=10, what="ARMED")
            pid = dashboard.pid
            assert pid is not None
            os.kill(pid, signal.SIGKILL)
            snap = wait_for(runtime, lambda s: s.counters["dashboard deaths"] == 1,
                            what="the death counted")  # fmt: skip
            assert any("dashboard process died (exit code -9)" in e for e in snap.events)
            assert said and said[0].startswith("dashboard process died (exit code -9)")
            assert dashboard.died == said[0]
            # The loop goes on, and Abort still works without the dashboard.
            ticks = snap.counters["ticks"]
            wait_for(runtime, lambda s: s.counters["ticks"] > ticks + 20, what="ticks go on")
            assert runtime.running and runtime.snapshot().state == "ARMED"
            runtime.submit(Intent(IntentKind.ABORT))
            wait_for(runtime, lambda s: s.device_state == "ABORTED", what="device ABORTED")
        finally:
            dashboard.stop()  # after a death: returns, does not hang
    assert len(said) == 1


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="finds the child in /proc")
@pytest.mark.parametrize("how", ["SIGTERM", "SIGKILL"])
def test_a_stopped_or_killed_fly_leaves_no_dashboard_process(how):
    """Under `--rt-priority` where the system allows it: the station real-time, its dashboard's
    process not (it is what the loop must not notice)."""
    probe = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))"
    permitted = subprocess.run([sys.executable, "-c", probe], capture_output=True).returncode == 0
    proc = subprocess.Popen(
        [sys.executable, "-m", "station.cli", "fly", "--manual", "--controller", "pid",
         "--dashboard-port", "0", "--wait", "120", *(("--rt-priority", "10") if permitted else ())],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )  # fmt: skip
    children: list[int] = []
    try:
        deadline = time.monotonic() + 90
        line = ""
        while time.monotonic() < deadline and not line.startswith("dashboard: "):
            readable, _, _ = select.select([proc.stdout], [], [], 0.5)
            line = proc.stdout.readline() if readable else ""
        assert line.startswith("dashboard: "), line
        children = [p for p in _children(proc.pid) if _running(p, MARKER)]
        assert len(children) == 1, _children(proc.pid)
        if permitted:
            assert os.sched_getscheduler(proc.pid) == os.SCHED_FIFO
            assert os.sched_getscheduler(children[0]) == os.SCHED_OTHER
        if how == "SIGTERM":
            proc.send_signal(signal.SIGTERM)
            proc.communicate(timeout=60)
            assert proc.returncode == 1, "nothing flown"  # a clean stop (exit 1: no flight)
            assert _gone(children[0], 1.0), "the station's stop ends its dashboard process"
        else:
            proc.kill()
            proc.wait(timeout=10)
            assert _gone(children[0], 5.0), "the dashboard process outlived its station"
    finally:
        for pid in children:
            if _running(pid, MARKER):
                with contextlib.suppress(OSError):
                    os.kill(pid, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=10)
