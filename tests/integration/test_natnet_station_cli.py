"""`rgblimp station --mocap natnet://...` as a user runs it, against a fake Motive on 127.0.0.1."""

from __future__ import annotations

import json
import subprocess
import sys

from tests.integration import natnet_fake_motive as fake
from tests.integration.device_client import ROOT
from tests.integration.natnet_fake_motive import FakeMotive

DEVICE = "udp://127.0.0.1:0?peer=127.0.0.1:9"
"""No vehicle answers there: the station waits, not ready, and reports what mocap it received."""


def _station(key, mocap: str, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "station.cli", "station", "--device", DEVICE, "--mocap", mocap,
         "--key", str(key), "--no-dashboard", "--controller", "pid", *extra],
        capture_output=True, text=True, timeout=120, cwd=ROOT,
    )  # fmt: skip


def _key(tmp_path):
    key = tmp_path / "blimp.key"
    subprocess.run(
        [sys.executable, "-m", "station.cli", "keygen", str(key)], check=True, cwd=ROOT,
        capture_output=True,
    )  # fmt: skip
    return key


def test_station_reads_a_natnet_unicast_stream(tmp_path):
    motive = FakeMotive((4, 1))
    motive.start()
    try:
        uri = f"natnet://127.0.0.1:{motive.command_port}?rigid_body=2&mode=unicast&local=127.0.0.1"
        result = _station(_key(tmp_path), uri, "--duration", "4", "--json")
    finally:
        motive.close()
    # No vehicle answers: the station says so and fails, and still counts the mocap it received.
    assert result.returncode == 1, result.stderr
    summary = json.loads(result.stdout)
    assert summary["problem"].startswith(f"no Identity from the device at {DEVICE}"), summary
    counters = summary["counters"]
    assert counters["mocap frames"] == motive.sent - len(fake.LOST_FRAMES), counters
    assert counters["mocap untracked"] == len(fake.LOST_FRAMES)
    assert counters["mocap malformed"] == 1


def test_station_words_natnet_uri_mistakes(tmp_path):
    result = _station(_key(tmp_path), "natnet://127.0.0.1?rigid_body=two")
    assert result.returncode == 2, result.stderr
    assert "rigid_body='two'" in result.stderr and "Traceback" not in result.stderr
