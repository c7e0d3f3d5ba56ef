"""Does the emulator keep up with the control loop, and at what CPU cost? (`rgblimp bench-emulator`)

Starts `rgblimp device-emulator --realtime` in a child process (telemetry at 50 Hz, mocap and
ground truth published to sinks in this process), arms and releases it, then for `--duration` s
sends setpoints at 40 Hz and heartbeats at 10 Hz on the wall clock while collecting telemetry.
The child's CPU time comes from /proc/<pid>/stat (utime + stime) over the measured window, so
the figure is the emulator's own use of one core, its link threads included.

Figures (`--json` prints them as one object, the shape scripts rely on):
    transport            the device link: udp or zenoh (`--transport`; mocap and truth are UDP)
    cpu_percent          emulator CPU over the window, % of one core
    idle_cpu_percent     the same while DISARMED with no traffic (the same run's baseline)
    telemetry_hz         telemetry frames received per second
    setpoints_hz         setpoints sent per second
    setpoint_accepted_fraction   setpoints the device accepted / sent (from its exit counters)
    watchdog_timeouts    telemetry frames reporting SETPOINT_TIMEOUT after the first setpoint was
                         applied (0 = every setpoint arrived within 250 ms of the previous one)
    worst_event_lag_ms   how late the emulator ran its most delayed event
    mocap_hz             mocap frames received per second
    calibration_ms       a fixed pure-Python workload timed in this process, to compare machines
"""

from __future__ import annotations

import json
import os
import secrets
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from comms import Link, open_link
from comms.udp import UdpLink
from firmware_protocol.codec import Codec, DecodeError, station_first_sequence
from firmware_protocol.keys import generate_key, write_key
from firmware_protocol.messages import (
    Arm,
    Heartbeat,
    Hello,
    Identity,
    Release,
    Setpoint,
    Telemetry,
    WatchdogState,
)
from station.common.cpu_time import stat_cpu_s
from station.common.errors import UserError
from station.simulation.emulated_vehicle import free_tcp_port

SETPOINT_PERIOD_S = 0.025
HEARTBEAT_EVERY = 4


def emulator_bench(transport: str, duration_s: float, idle_s: float) -> dict[str, Any]:
    """The figures of the module docstring, with a fresh key in a temporary directory."""
    with tempfile.TemporaryDirectory() as tmp:
        key_path = Path(tmp) / "bench.key"
        key = generate_key()
        write_key(key_path, key)
        figures: dict[str, Any] = {"transport": transport}
        figures.update(_bench(key, key_path, transport, duration_s, idle_s))
    return figures


def _cpu_s(pid: int) -> float:
    return stat_cpu_s(f"/proc/{pid}/stat")


def _calibration_ms() -> float:
    start = time.perf_counter()
    total = 0
    for i in range(300_000):
        total += i * i % 7
    return (time.perf_counter() - start) * 1000


def _device_uris(transport: str) -> tuple[str, str | None]:
    """(emulator --listen URI, client URI or None when it follows from the bound UDP port)."""
    if transport == "udp":
        return "udp://127.0.0.1:0", None
    port, base = free_tcp_port(), f"bench{os.getpid()}/1"
    return (
        f"zenoh://?key={base}&role=device&listen=tcp/127.0.0.1:{port}",
        f"zenoh://tcp/127.0.0.1:{port}?key={base}",
    )


def _bench(
    key: bytes, key_path: Path, transport: str, duration_s: float, idle_s: float
) -> dict[str, Any]:
    calibration = _calibration_ms()
    listen, client_uri = _device_uris(transport)
    with open_link("udp://127.0.0.1:0", queue_size=4096) as mocap, open_link(
        "udp://127.0.0.1:0", queue_size=4096
    ) as truth:  # fmt: skip
        child = subprocess.Popen(
            [sys.executable, "-m", "station.cli", "device-emulator", "--realtime",
             "--listen", listen, "--key", str(key_path), "--telemetry-hz", "50",
             "--mocap", f"udp://127.0.0.1:0?peer=127.0.0.1:{_udp_port(mocap)}",
             "--truth", f"udp://127.0.0.1:0?peer=127.0.0.1:{_udp_port(truth)}"],
            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        try:
            if child.stdout is None or child.stderr is None:
                raise RuntimeError("the emulator was started without its output pipes")
            ready = json.loads(child.stdout.readline() or "{}")
            if not ready.get("ready"):
                raise UserError(f"the emulator did not start: {child.stderr.read()[-2000:]}")
            client_uri = client_uri or f"udp://127.0.0.1:0?peer=127.0.0.1:{ready['udp_port']}"
            figures = _drive(child, client_uri, key, duration_s, idle_s, mocap, truth)
        finally:
            if child.poll() is None:
                child.terminate()
            out, _ = child.communicate(timeout=30)
    summary = json.loads(out.strip().splitlines()[-1]) if out.strip() else {}
    accepted = summary.get("setpoints_accepted", 0)
    figures["setpoint_accepted_fraction"] = round(accepted / max(1, figures.pop("_sent")), 4)
    figures["worst_event_lag_ms"] = summary.get("worst_event_lag_ms")
    figures["calibration_ms"] = round(calibration, 1)
    return figures


def _udp_port(link: Link) -> int:
    """The local port of a UDP link bound to port 0 (known only once it is open)."""
    if not isinstance(link, UdpLink):
        raise TypeError(f"{link.uri!r} is not a UDP link")
    return link.local_address[1]


def _drain(link) -> int:
    count = 0
    while link.recv(timeout=0) is not None:
        count += 1
    return count


def _handshake(link: Any, codec: Codec, send: Any, timeout_s: float = 10.0) -> None:
    """Hello until the Identity answering it arrives, then speak that boot's session (as the
    station does: firmware_protocol/session.py)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        nonce = secrets.randbits(32) or 1
        send(Hello(nonce=nonce))
        until = time.monotonic() + 0.5
        while (left := until - time.monotonic()) > 0:
            data = link.recv(timeout=left)
            if data is None:
                break
            try:
                message = codec.decode(data).message
            except DecodeError:
                continue
            if isinstance(message, Identity) and message.hello_nonce == nonce:
                codec.bind(message.boot_id)
                return
    raise UserError(f"bench-emulator: no Identity answering our Hello within {timeout_s:g} s")


def _drive(child, uri: str, key: bytes, duration_s, idle_s, mocap, truth) -> dict[str, Any]:
    codec = Codec(0, key, first_sequence=station_first_sequence(time.time()))
    with open_link(uri, queue_size=4096) as link:
        if hasattr(link, "wait_matched") and not link.wait_matched(10.0):
            raise UserError(f"bench-emulator: the emulator's Zenoh session did not match on {uri}")

        def send(message) -> None:
            link.send(codec.encode(message, timestamp_us=time.time_ns() // 1000))

        _handshake(link, codec, send)
        cpu0, t0 = _cpu_s(child.pid), time.monotonic()
        time.sleep(idle_s)
        idle = (_cpu_s(child.pid) - cpu0) / (time.monotonic() - t0)
        send(Heartbeat())
        send(Arm())
        send(Release())
        time.sleep(0.1)
        _drain(mocap), _drain(truth)
        while link.recv(timeout=0) is not None:
            pass
        telemetry = timeouts = sent = mocap_frames = 0
        applying = False
        cpu0, t0 = _cpu_s(child.pid), time.monotonic()
        next_s = t0
        while (now := time.monotonic()) - t0 < duration_s:
            if now >= next_s:
                if sent % HEARTBEAT_EVERY == 0:
                    send(Heartbeat())
                send(Setpoint(thrust_gf=8.0, delta_x_mm=10.0, delta_y_mm=0.0, valid_for_ms=250))
                sent += 1
                next_s += SETPOINT_PERIOD_S
                mocap_frames += _drain(mocap)
                _drain(truth)
            data = link.recv(timeout=max(0.0, next_s - time.monotonic()))
            if data is None:
                continue
            try:
                frame = codec.decode(data)
            except DecodeError:
                continue
            if isinstance(frame.message, Telemetry):
                telemetry += 1
                watchdog = frame.message.watchdog
                applying = applying or watchdog is WatchdogState.OK
                timeouts += applying and watchdog is WatchdogState.SETPOINT_TIMEOUT
        elapsed = time.monotonic() - t0
        cpu = (_cpu_s(child.pid) - cpu0) / elapsed
    return {
        "duration_s": round(elapsed, 2),
        "cpu_percent": round(100 * cpu, 1),
        "idle_cpu_percent": round(100 * idle, 1),
        "telemetry_hz": round(telemetry / elapsed, 1),
        "setpoints_hz": round(sent / elapsed, 1),
        "mocap_hz": round(mocap_frames / elapsed, 1),
        "watchdog_timeouts": timeouts,
        "_sent": sent,
    }
