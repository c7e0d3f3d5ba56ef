"""`rgblimp fly` (real time, the README's main job) and `rgblimp station` as a user runs them."""

from __future__ import annotations

import contextlib
import functools
import json
import os
import re
import select
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from comms import LinkOpenError, open_link
from firmware_protocol.keys import generate_key, write_key
from station.runtime.device_session import DeviceSession
from station.runtime.flight_log import read_log
from station.simulation.emulated_vehicle import EmulatedVehicle
from tests.integration.cli import rgblimp
from tests.integration.device_client import ROOT

_rgblimp = functools.partial(rgblimp, timeout=120)


def _key_file(tmp_path, vehicle: EmulatedVehicle):
    """The emulated vehicle's key in a file for a station process (the emulator itself gets it
    on its stdin, no file)."""
    path = tmp_path / "vehicle.key"
    write_key(path, vehicle.key)
    return str(path)


def test_fly_in_real_time_with_mhe_mpc_and_the_dashboard(tmp_path):
    log = tmp_path / "fly.mcap"
    result = _rgblimp(
        "fly", "--controller", "mhe-mpc", "--duration", "3", "--linger", "0",
        "--dashboard-port", "0", "--log", str(log), "--json", "--stats",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)  # one JSON document: the dashboard banner is on stderr
    assert "dashboard: http://127.0.0.1:" in result.stderr
    assert report["mode"] == "realtime" and report["controller"] == "mhe-mpc"
    assert report["exit_reason"] == "time-limit", report["station"]
    track = report["track"]
    assert track[0]["t_s"] == 0.0 and track[-1]["t_s"] >= 2.9
    assert track[-1]["x_m"] > 1.0 and abs(track[-1]["y_m"]) < 0.3
    station = report["station"]
    assert station["counters"]["setpoints sent"] >= 100
    assert station["counters"].get("controller failures", 0) == 0, station
    assert report["emulator"]["setpoints_accepted"] >= 100, report["emulator"]
    print("mhe-mpc control loop:", station["loop"])
    assert log.stat().st_size > 0
    # The campaign's judge reads the real-time log: the emulator's ground truth, the same end.
    judged = _rgblimp("report", str(log), "--json")
    assert judged.returncode == 0, judged.stderr
    verdict = json.loads(judged.stdout)
    assert verdict["source"] == "truth" and verdict["exit_reason"] == "time-limit"
    assert verdict["metrics"]["duration_s"] == pytest.approx(track[-1]["t_s"], abs=0.1)
    assert verdict["metrics"]["final_x_m"] == pytest.approx(track[-1]["x_m"], abs=0.1)


def test_fly_with_an_rt_priority_flies_its_loop_under_sched_fifo():
    result = _rgblimp("fly", "--controller", "pid", "--duration", "2", "--linger", "0",
                      "--no-dashboard", "--rt-priority", "10", "--json", "--stats")  # fmt: skip
    probe = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))"
    if subprocess.run([sys.executable, "-c", probe], capture_output=True).returncode != 0:
        assert result.returncode == 2 and "refused real-time scheduling" in result.stderr
        return
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["exit_reason"] == "time-limit", report["station"]
    assert report["station"]["loop"]["scheduling"] == "SCHED_FIFO 10"


def test_fly_over_zenoh_flies_the_same_flight_through_a_zenoh_session():
    result = _rgblimp(
        "fly", "--transport", "zenoh", "--controller", "pid", "--duration", "3", "--linger", "0",
        "--no-dashboard", "--json",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["exit_reason"] == "time-limit", report["station"]
    assert report["track"][-1]["x_m"] > 1.0
    link = report["station"]["link"]
    assert link["frames_received"] > 100 and link["rejected_total"] == 0, link
    assert report["emulator"]["setpoints_accepted"] >= 80, report["emulator"]


def test_fly_without_a_c_compiler_flies_the_pid_and_says_so():
    no_compiler = {**os.environ, "PATH": "/nonexistent", "CC": ""}
    result = _rgblimp("fly", "--duration", "2", "--no-dashboard", env=no_compiler)
    assert result.returncode == 0, result.stderr
    assert "no C compiler found" in result.stderr and "flying the PID" in result.stderr
    assert "rgblimp-q, pid, wind calm (real time)" in result.stdout
    assert "ended after 2.0 s (time-limit)" in result.stdout


def test_station_flies_nothing_until_told_and_stops_cleanly(tmp_path):
    with EmulatedVehicle() as vehicle:
        result = _rgblimp(
            "station", "--device", vehicle.device_uri, "--mocap", vehicle.mocap_uri,
            "--key", _key_file(tmp_path, vehicle), "--controller", "pid", "--no-dashboard",
            "--duration", "2", "--json",
        )  # fmt: skip
        emulator = vehicle.stop()
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["state"] == "READY" and summary["problem"] is None, summary
    assert summary["counters"].get("setpoints sent", 0) == 0
    assert emulator.get("state") == "DISARMED", (emulator, vehicle.stderr_text[-3000:])


def _short_arena(tmp_path):
    """The paper's arena, 2 m long: a real-time flight over in about 2 s."""
    paper = (ROOT / "station" / "params" / "arenas" / "paper.toml").read_text()
    path = tmp_path / "short.toml"
    path.write_text(paper.replace("length_m = 6.0", "length_m = 2.0", 1))
    return str(path)


def test_station_auto_arms_releases_flies_once_and_stops(tmp_path):
    arena = _short_arena(tmp_path)
    with EmulatedVehicle(arena=arena) as vehicle:
        start = time.monotonic()
        result = _rgblimp(
            "station", "--device", vehicle.device_uri, "--mocap", vehicle.mocap_uri,
            "--key", _key_file(tmp_path, vehicle), "--controller", "pid", "--no-dashboard",
            "--arena", arena, "--auto", "--duration", "60", "--json",
        )  # fmt: skip
        took_s = time.monotonic() - start
        emulator = vehicle.stop()
    assert result.returncode == 0, result.stderr
    assert "waiting for READY, then arming and releasing" in result.stderr
    summary = json.loads(result.stdout)
    assert summary["state"] == "ENDED" and summary["end_reason"] == "arena-end", summary
    assert summary["counters"]["setpoints sent"] > 40
    assert emulator["setpoints_accepted"] > 40 and emulator["state"] == "DISARMED", emulator
    assert took_s < 40, "the station stops at the flight's end, not at --duration"


def test_fly_passes_its_faults_file_to_the_emulator(tmp_path):
    faults = tmp_path / "faults.toml"
    faults.write_text('wind = "crosswind-0.5"\nreboot_at_s = [2.5]\n')
    result = _rgblimp(
        "fly", "--controller", "pid", "--no-dashboard", "--linger", "0", "--faults", str(faults),
        "--json",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["wind"] == "crosswind-0.5", "the file's wind, --wind not given"
    assert report["station"]["abort_reason"] == "the device rebooted during the flight", report
    assert report["exit_reason"] == "aborted"


@pytest.fixture
def silent_device():
    """A UDP socket on 127.0.0.1 that takes the station's datagrams and never answers."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        yield f"udp://127.0.0.1:0?peer=127.0.0.1:{sock.getsockname()[1]}"


@pytest.fixture
def key_path(tmp_path):
    path = tmp_path / "vehicle.key"
    write_key(path, generate_key())
    return path


def test_a_station_that_never_hears_the_device_says_why_and_fails(silent_device, key_path):
    common = [
        "station", "--device", silent_device, "--mocap", "udp://127.0.0.1:0",
        "--key", str(key_path), "--controller", "pid", "--no-dashboard", "--duration", "1.5",
    ]  # fmt: skip
    why = re.compile(
        rf"no Identity from the device at {re.escape(silent_device)} within 1\.[45] s: is it"
        r" powered, on this network, and is the key right\?"
    )

    result = _rgblimp(*common)
    assert result.returncode == 1, result.stderr
    assert "station stopped in state DISCONNECTED" in result.stdout
    assert why.search(result.stderr), result.stderr

    result = _rgblimp(*common, "--json")
    assert result.returncode == 1, result.stderr
    summary = json.loads(result.stdout)
    old_keys = {"state", "abort_reason", "end_reason", "controller", "counters", "link", "log"}
    assert old_keys | {"error", "problem"} <= set(summary), summary
    assert summary["state"] == "DISCONNECTED" and summary["error"] is None
    assert why.fullmatch(summary["problem"]), summary["problem"]


NOT_LOCAL = "203.0.113.1"  # TEST-NET-3 (RFC 5737): documentation only, no machine's address


def test_the_devices_own_address_as_device_uri_is_taken_as_its_peer(key_path):
    uri = f"udp://{NOT_LOCAL}:47000"
    as_peer = f"udp://0.0.0.0:0?peer={NOT_LOCAL}:47000"
    with pytest.raises(LinkOpenError, match="cannot bind"):
        open_link(uri)  # comms keeps its meaning for every other link: bind there
    session = DeviceSession(uri, key=None)
    try:
        assert session.link.peer == (NOT_LOCAL, 47000) and session.uri == as_peer
    finally:
        session.close()

    result = _rgblimp(
        "station", "--device", uri, "--mocap", "udp://127.0.0.1:0", "--key", str(key_path),
        "--controller", "pid", "--no-dashboard", "--duration", "1.5", "--json",
    )  # fmt: skip
    assert result.returncode == 1, result.stderr
    told = "not an address of this machine, so it is taken as the device's: sending to it from"
    assert f"{told} {as_peer}" in result.stderr, result.stderr
    problem = json.loads(result.stdout)["problem"]
    assert problem.startswith(f"no Identity from the device at {as_peer} within"), problem


def test_a_device_uri_on_a_busy_local_port_names_the_peer_form(key_path):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        port = busy.getsockname()[1]
        result = _rgblimp(
            "station", "--device", f"udp://127.0.0.1:{port}", "--mocap", "udp://127.0.0.1:0",
            "--key", str(key_path), "--controller", "pid", "--no-dashboard", "--duration", "1",
        )  # fmt: skip
    assert result.returncode == 2, result.stderr
    assert "in use" in result.stderr, result.stderr
    assert f"if the device listens there, give udp://0.0.0.0:0?peer=127.0.0.1:{port}" in (
        result.stderr
    )


def test_station_errors_are_worded(tmp_path):
    bad_key = tmp_path / "bad.key"
    bad_key.write_text("not hex\n")
    bad_key.chmod(0o600)  # private, so what is refused is its content
    common = ["--device", "udp://127.0.0.1:0?peer=127.0.0.1:9", "--mocap", "udp://127.0.0.1:0"]
    result = _rgblimp("station", *common, "--key", str(bad_key), "--no-dashboard")
    assert result.returncode == 2 and "--key" in result.stderr and "Traceback" not in result.stderr
    assert "non-hex" in result.stderr, result.stderr

    good_key = tmp_path / "good.key"
    assert _rgblimp("keygen", str(good_key)).returncode == 0
    result = _rgblimp("station", "--device", "tcp://nowhere", "--mocap", "udp://127.0.0.1:0",
                      "--key", str(good_key), "--no-dashboard")  # fmt: skip
    assert result.returncode == 2 and "tcp://nowhere" in result.stderr, result.stderr
    assert "Traceback" not in result.stderr

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        result = _rgblimp("station", *common, "--key", str(good_key), "--dashboard-port",
                          str(port), "--duration", "1")  # fmt: skip
    assert result.returncode == 2, result.stderr
    assert f"--dashboard-port {port}" in result.stderr and "in use" in result.stderr


@pytest.mark.parametrize("args", [["--linger", "-1"], ["--duration", "0"]])
def test_fly_rejects_bad_numbers(args):
    result = _rgblimp("fly", "--no-dashboard", *args)
    assert result.returncode == 2 and args[0] in result.stderr


def test_a_killed_station_leaves_a_readable_log_of_what_it_received(tmp_path):
    log = tmp_path / "killed.mcap"
    with EmulatedVehicle() as vehicle:
        proc = subprocess.Popen(
            [sys.executable, "-m", "station.cli", "station", "--device", vehicle.device_uri,
             "--mocap", vehicle.mocap_uri, "--key", _key_file(tmp_path, vehicle),
             "--controller", "pid", "--no-dashboard", "--log", str(log)],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        try:
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline and (
                not log.exists() or len(read_log(log)["/mocap"]) < 90
            ):
                time.sleep(0.2)
        finally:
            proc.kill()  # no chance to close the log
            proc.communicate(timeout=10)
    records = read_log(log)
    frames = [r["frame_number"] for r in records["/mocap"]]
    assert len(frames) >= 90 and frames == sorted(set(frames))
    assert records["/telemetry"] and records["/events"]


def _foreground_job() -> None:
    """In the child before exec: SIGINT at its default, as a shell starts a foreground job (a
    background job's children would inherit SIGINT ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start_job(*args: str) -> subprocess.Popen:
    """`rgblimp ARGS` in a process group of its own, which a terminal's Ctrl-C signals whole."""
    return subprocess.Popen(
        [sys.executable, "-m", "station.cli", *args], cwd=ROOT, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, process_group=0, preexec_fn=_foreground_job,
    )  # fmt: skip


def _end_job(proc: subprocess.Popen) -> None:
    """Kill what is left of the job (a failed test), the child's own children included."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    if proc.returncode is None:
        proc.communicate(timeout=10)


@pytest.mark.parametrize(
    ("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 0)], ids=["SIGINT", "SIGTERM"]
)
def test_ctrl_c_on_the_station_leaves_the_device_safe_and_exits_130(tmp_path, sig, code):
    log = tmp_path / "station.mcap"
    with EmulatedVehicle() as vehicle:
        proc = _start_job(
            "station", "--device", vehicle.device_uri, "--mocap", vehicle.mocap_uri,
            "--key", _key_file(tmp_path, vehicle), "--controller", "pid", "--no-dashboard",
            "--log", str(log), "--json",
        )  # fmt: skip
        try:
            deadline = time.monotonic() + 30  # the loop runs once the device's frames are logged
            while time.monotonic() < deadline and (
                not log.exists() or not read_log(log)["/telemetry"]
            ):
                time.sleep(0.1)
            os.killpg(proc.pid, sig)
            out, err = proc.communicate(timeout=30)
        finally:
            _end_job(proc)
        emulator = vehicle.stop()
    assert proc.returncode == code, err
    summary = json.loads(out)  # printed as on any other stop
    assert summary["state"] in ("CONNECTED", "READY") and summary["problem"] is None, summary
    assert emulator.get("state") == "DISARMED", emulator


def test_ctrl_c_on_a_real_time_flight_prints_the_report_and_exits_130():
    proc = _start_job(
        "fly", "--controller", "pid", "--no-dashboard", "--duration", "20", "--linger", "0"
    )
    try:
        readable, _, _ = select.select([proc.stdout], [], [], 60)
        line = proc.stdout.readline() if readable else ""
        assert line.startswith("waiting for READY"), line  # the emulator and station are up
        time.sleep(1.5)  # well into the flight: READY, armed and released take about a second
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=30)
        with pytest.raises(ProcessLookupError):
            os.killpg(proc.pid, 0)  # nothing of the job is left: its emulator child ended too
    finally:
        _end_job(proc)
    assert proc.returncode == 130, err
    assert "rgblimp-q, pid, wind calm (real time)" in out, out
    assert "(interrupted)" in out or "not flown" in out, out


def _children(pid: int) -> list[int]:
    """The processes whose parent is `pid`, from /proc/*/stat."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        with contextlib.suppress(OSError, IndexError, ValueError):
            if int(stat.read_text().rsplit(")", 1)[1].split()[1]) == pid:
                found.append(int(stat.parent.name))
    return found


def _running(pid: int, marker: str) -> bool:
    """Whether `pid` is a live (not zombie) process whose command line holds `marker`."""
    try:
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return marker in cmdline and state != "Z"


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="finds the child in /proc")
def test_a_fly_killed_with_sigkill_takes_its_emulator_along_and_leaves_no_key(tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    proc = subprocess.Popen(
        [sys.executable, "-m", "station.cli", "fly", "--controller", "pid", "--no-dashboard",
         "--linger", "0", "--duration", "30"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "TMPDIR": str(tmp)},
    )  # fmt: skip
    emulators: list[int] = []
    try:
        readable, _, _ = select.select([proc.stdout], [], [], 60)
        line = proc.stdout.readline() if readable else ""
        assert line.startswith("waiting for READY"), line  # the emulator and station are up
        emulators = [p for p in _children(proc.pid) if _running(p, "device-emulator")]
        assert len(emulators) == 1, _children(proc.pid)
        time.sleep(1.5)  # armed, released and flying: the emulator is busy
        proc.kill()
        proc.wait(timeout=10)
        killed = time.monotonic()
        while _running(emulators[0], "device-emulator") and time.monotonic() - killed < 5:
            time.sleep(0.01)
        gone_after_s = time.monotonic() - killed
    finally:
        for pid in emulators:
            if _running(pid, "device-emulator"):
                os.kill(pid, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=10)
    print(f"the orphaned emulator ended {gone_after_s * 1000:.0f} ms after its parent's SIGKILL")
    assert gone_after_s < 1.0
    left = [p for p in tmp.rglob("*") if "rgblimp-fly" in str(p) or p.suffix == ".key"]
    assert not left, left


def test_an_emulator_that_dies_says_so_instead_of_an_empty_summary():
    vehicle = EmulatedVehicle()
    vehicle.proc.kill()
    vehicle.proc.wait(timeout=10)
    summary = vehicle.stop()
    assert summary["exit_code"] == -9 and summary["error"], summary
    assert "setpoints_accepted" not in summary


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full, a full disk")
@pytest.mark.parametrize("log", ["/dev/full", "{tmp}/absent/flight.mcap"])
def test_a_log_that_cannot_be_written_refuses_the_start(key_path, tmp_path, log):
    log = log.format(tmp=tmp_path)
    with EmulatedVehicle() as vehicle:
        result = _rgblimp(
            "station", "--device", vehicle.device_uri, "--mocap", vehicle.mocap_uri,
            "--key", str(key_path), "--controller", "pid", "--no-dashboard", "--auto",
            "--duration", "5", "--log", log,
        )  # fmt: skip
        emulator = vehicle.stop()
    assert result.returncode == 2, result.stderr
    assert f"--log: the flight log {log} cannot be" in result.stderr, result.stderr
    assert "the station does not fly without it" in result.stderr
    assert emulator["setpoints_accepted"] == 0 and emulator["state"] == "DISARMED", emulator
