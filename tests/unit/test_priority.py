"""`--rt-priority` (station/runtime/priority.py): SCHED_FIFO for the station's threads and what
they start, until a child drops it; a refusal or a bad priority said in words. The real-time
check runs in a child process so this one's scheduling stays as it was."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from station.cli import build_parser
from station.common.errors import UserError
from station.runtime.priority import current_policy, use_realtime_priority

ROOT = Path(__file__).resolve().parents[2]

CHILD = """
import json, subprocess, sys, threading
from station.common.errors import UserError
from station.runtime.priority import current_policy, use_realtime_priority
try:
    use_realtime_priority(7)
except UserError as exc:
    print(json.dumps({"refused": str(exc)}))
    raise SystemExit(0)
seen = {}
t = threading.Thread(target=lambda: seen.update(thread=current_policy()))
t.start(); t.join()
def child(code):
    return subprocess.run([sys.executable, "-c", "from station.runtime.priority import *;" + code],
                          capture_output=True, text=True, check=True).stdout.strip()
print(json.dumps({"main": current_policy(), **seen, "child": child("print(current_policy())"),
                  "dropped": child("ordinary_priority(); print(current_policy())")}))
"""


def _permitted() -> bool:
    """Whether this machine lets an unprivileged call take SCHED_FIFO (root, CAP_SYS_NICE or an
    rtprio limit), asked of the kernel directly in a throwaway process."""
    probe = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))"
    return subprocess.run([sys.executable, "-c", probe], capture_output=True).returncode == 0


def test_the_station_threads_run_real_time_and_a_child_can_drop_it():
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run(
        [sys.executable, "-c", CHILD], capture_output=True, text=True, env=env, check=True
    )
    result = json.loads(out.stdout)
    if _permitted():
        assert result == {"main": "SCHED_FIFO 7", "thread": "SCHED_FIFO 7",
                          "child": "SCHED_FIFO 7", "dropped": "SCHED_OTHER"}  # fmt: skip
    else:
        assert "refused real-time scheduling" in result["refused"]
        assert "CAP_SYS_NICE" in result["refused"] and "ulimit -r" in result["refused"]


@pytest.mark.parametrize("priority", [0, 100, -3])
def test_a_priority_out_of_range_is_refused_before_asking_the_system(priority):
    with pytest.raises(UserError, match=rf"--rt-priority {priority}: expected 1\.\.99"):
        use_realtime_priority(priority)
    assert current_policy() == "SCHED_OTHER"


@pytest.mark.parametrize("command", ["fly", "station", "device-emulator", "bench-dashboard"])
def test_the_live_commands_take_an_rt_priority(command):
    required = {
        "station": ["--mocap", "udp://127.0.0.1:0"],
        "device-emulator": ["--listen", "udp://127.0.0.1:0", "--key", "k"],
    }.get(command, [])
    args = build_parser().parse_args([command, *required, "--rt-priority", "20"])
    assert args.rt_priority == 20
    assert build_parser().parse_args([command, *required]).rt_priority is None


def test_fly_refuses_an_rt_priority_in_lockstep(capsys):
    from station.cli import main

    assert main(["fly", "--lockstep", "--rt-priority", "20"]) == 2
    assert "--rt-priority needs the real-time flight" in capsys.readouterr().err
