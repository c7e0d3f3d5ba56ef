"""The emulator on the wall clock (hardware-in-the-loop mode) and its command-line errors.

Nothing here asserts on speed: rates and timing are read from the device's and the mocap's own
timestamps, which must sit on their period grids whatever the machine's load.
"""

from __future__ import annotations

import json
import select
import signal
import subprocess
import sys
import time

import pytest

from firmware_protocol.keys import load_key
from firmware_protocol.messages import Arm, DeviceState, Heartbeat, Release, Setpoint, Telemetry
from firmware_protocol.timing import TELEMETRY_PERIOD_MS
from station.mocap.adapter import MocapInput
from station.mocap.datagram import MocapStream
from tests.integration.device_client import ROOT, START_TIMEOUT_S, DeviceClient
from tests.integration.emulator_fixtures import emulator, key_file

__all__ = ["emulator", "key_file"]  # fixtures used by name


def test_realtime_flight_with_mocap_and_a_clean_sigterm(emulator, key_file):
    with MocapStream("udp://127.0.0.1:0", body_id=1) as mocap:
        mocap_port = mocap.link.local_address[1]
        emu = emulator(
            "--listen", "udp://127.0.0.1:0", "--key", str(key_file), "--realtime",
            "--mocap", f"udp://127.0.0.1:0?peer=127.0.0.1:{mocap_port}",
        )  # fmt: skip
        client = DeviceClient(f"udp://127.0.0.1:0?peer=127.0.0.1:{emu.port}", load_key(key_file))
        with client:
            client.connect()
            client.send(Heartbeat())
            client.answer_to(client.send(Arm()))
            client.answer_to(client.send(Release()))
            start = time.monotonic()
            k = 0
            while time.monotonic() - start < 1.5:
                if k % 4 == 0:
                    client.send(Heartbeat())
                client.send(Setpoint(thrust_gf=9.0, delta_x_mm=0, delta_y_mm=0, valid_for_ms=250))
                k += 1
                client.poll(timeout=0.025)
            client.poll(timeout=0.1)
            code, summary = emu.stop()
        samples = mocap.poll()
    assert code == 0 and summary["stopped"], summary
    assert summary["setpoints_accepted"] >= 1
    telemetry = [f for f in client.telemetry() if f.message.state is DeviceState.RELEASED]
    assert telemetry and max(f.message.thrust_gf for f in telemetry) == 9.0
    stamps = [f.header.timestamp_us for f in client.telemetry()]
    assert stamps == sorted(stamps) and all(t % (TELEMETRY_PERIOD_MS * 1000) == 0 for t in stamps)
    assert samples, "no mocap frames"
    numbers = [s.frame_number for s in samples]
    assert numbers == sorted(numbers)
    for s in samples:
        assert s.capture_time_s == pytest.approx(s.frame_number / 60.0, abs=1e-6)
    station = MocapInput()
    pose = station.push(samples[-1])
    assert pose[2] < 0  # above the floor, NED


def test_without_a_mode_flag_it_runs_on_the_wall_clock_with_stdin_closed(key_file):
    # Started by hand or by a service manager, stdin is a terminal or /dev/null: a lockstep
    # emulator would read end of input and quit at once instead of serving the device link.
    proc = subprocess.Popen(
        [sys.executable, "-m", "station.cli", "device-emulator",
         "--listen", "udp://127.0.0.1:0", "--key", str(key_file)],
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        cwd=ROOT,
    )  # fmt: skip
    try:
        readable, _, _ = select.select([proc.stdout], [], [], START_TIMEOUT_S)
        ready = json.loads(proc.stdout.readline() or "{}") if readable else {}
        assert ready.get("mode") == "realtime", ready
        peer = f"udp://127.0.0.1:0?peer=127.0.0.1:{ready['udp_port']}"
        with DeviceClient(peer, load_key(key_file)) as client:
            client.connect()
            client.send(Heartbeat())
            # Telemetry flows on the wall clock: nobody steps the time.
            client.wait_for(lambda f: isinstance(f.message, Telemetry), 5.0, "telemetry")
        assert proc.poll() is None
    finally:
        proc.terminate()
        out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    assert json.loads(out.strip().splitlines()[-1])["stopped"] is True


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--listen", "udp://nowhere"], "--listen"),
        (["--listen", "udp://127.0.0.1:0", "--key", "/nonexistent.key"], "does not exist"),
        (["--listen", "udp://127.0.0.1:0", "--vehicle", "rgblimp"], "moving-mass arm"),
        (["--listen", "udp://127.0.0.1:0", "--vehicle", "blimpo"], "unknown vehicle"),
        (["--listen", "udp://127.0.0.1:0", "--wind", "gale"], "unknown wind scenario"),
        (["--listen", "udp://127.0.0.1:0", "--loss-percent", "120"], "loss_percent"),
        (["--listen", "udp://127.0.0.1:0", "--device-id", "0"], "device_id"),
    ],
)
def test_bad_arguments_are_user_errors(key_file, args, message):
    if "--key" not in args:
        args = [*args, "--key", str(key_file)]
    result = subprocess.run(
        [sys.executable, "-m", "station.cli", "device-emulator", *args],
        capture_output=True, text=True, timeout=60, cwd=ROOT,
    )  # fmt: skip
    assert result.returncode == 2, result.stderr
    assert message in result.stderr and "Traceback" not in result.stderr


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_the_emulator_cleanly_in_either_mode(emulator, key_file, sig):
    for mode in ("--lockstep", "--realtime"):
        emu = emulator("--listen", "udp://127.0.0.1:0", "--key", str(key_file), mode)
        emu.proc.send_signal(sig)
        out, err = emu.proc.communicate(timeout=20)
        assert emu.proc.returncode == 0, err
        assert json.loads(out.strip().splitlines()[-1])["stopped"] is True
