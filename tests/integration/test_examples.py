"""Every script in examples/ runs and prints what it says it does (DESIGN.md example 10)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))


def _run(name: str, *args: str) -> str:
    env = dict(
        os.environ,
        PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])),
    )
    result = subprocess.run(
        [sys.executable, str(ROOT / "examples" / name), *args],
        capture_output=True, text=True, timeout=300, cwd=ROOT, env=env,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    return result.stdout


def test_every_example_is_tested_here():
    tested = set(re.findall(r'_run\("([^"]+)"', Path(__file__).read_text()))
    assert {p.name for p in EXAMPLES} == tested


def test_a_lockstep_flight_prints_its_metrics_and_counters():
    out = _run("01_lockstep_flight.py", "--controller", "pid", "--wind", "crosswind-1.0")
    assert out.startswith("pid in crosswind-1.0: arena-end after ")
    final_y = float(re.search(r"final y ([+-][0-9.]+) m", out).group(1))
    assert 0.3 < final_y < 1.0  # pushed off the line by the fan, not out of the corridor
    assert re.search(r"setpoints \d{3}, mocap frames \d{3}", out)


def test_your_own_controller_flies_beside_the_pid():
    out = _run("02_own_controller.py", "--wind", "crosswind-0.5")
    rows = [line for line in out.splitlines() if "final y" in line]
    assert len(rows) == 2 and rows[0].startswith("heading-hold (yours)") and "arena-end" in rows[0]
    assert all(abs(float(re.search(r"final y ([+-][0-9.]+)", r).group(1))) < 1.0 for r in rows)


def test_a_flight_log_is_read_back_topic_by_topic(tmp_path):
    out = _run("03_read_flight_log.py")
    counts = dict(re.findall(r"^(/\w+)\s+(\d+) records$", out, flags=re.MULTILINE))
    assert int(counts["/command"]) > 250 and int(counts["/mocap"]) > 400
    assert "event at    0.00 s: released" in out and "flight over: arena-end" in out


def test_the_real_time_station_is_driven_from_a_script():
    out = _run("04_realtime_station.py", "--controller", "pid")
    assert out.startswith("ENDED: arena-end after ")
    assert "rejected {}" in out
