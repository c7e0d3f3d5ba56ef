"""The device emulator process and a test client over real Zenoh sessions on 127.0.0.1.

Both sessions use explicit endpoints (the emulator listens, the client connects), multicast
scouting off, a key prefix of their own; every session is closed by the fixtures. The abort,
refused-frame and reboot checks are the UDP tests' own (tests/integration/device_checks.py).
"""

from __future__ import annotations

import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
from typing import Any

from firmware_protocol.keys import load_key
from firmware_protocol.messages import (
    Ack,
    Arm,
    DeviceState,
    Heartbeat,
    Identity,
    NackReason,
    Release,
    Setpoint,
    Telemetry,
    WatchdogState,
)
from station.mocap.adapter import MocapInput
from station.mocap.datagram import MocapStream
from tests.integration.conftest import free_tcp_port
from tests.integration.device_checks import (
    check_abort_latches_until_reset_abort,
    check_forged_replayed_and_corrupted_frames_are_counted,
    check_reboot_is_visible,
)
from tests.integration.device_client import DeviceClient
from tests.integration.emulator_fixtures import emulator, fly, key_file

__all__ = ["emulator", "key_file"]  # fixtures used by name

CRUISE = Setpoint(thrust_gf=10.0, delta_x_mm=20.0, delta_y_mm=0.0, valid_for_ms=1000)


def _start_on_free_port(emulator, key_file, base: str, *extra: str, mocap: bool = True):
    """The lockstep emulator listening on free ports; (process, device port, mocap port or None)."""
    for _ in range(5):
        port, mocap_port = free_tcp_port(), free_tcp_port() if mocap else None
        listen = f"zenoh://?key={base}&role=device&listen=tcp/127.0.0.1:{port}"
        if mocap:
            # Its own session and listener: Zenoh peers do not route between two other peers.
            uri = f"zenoh://?key={base}&role=device&tx=mocap&rx=&listen=tcp/127.0.0.1:{mocap_port}"
            extra = ("--mocap", uri, *extra)
        try:
            emu = emulator("--listen", listen, "--key", str(key_file), "--lockstep", *extra)
        except RuntimeError as exc:
            if "in use" in str(exc):
                continue
            raise
        return emu, port, mocap_port
    raise AssertionError("no free port for the emulator's Zenoh listener")


def _station_uri(port: int, base: str) -> str:
    """A station-side session connecting to the emulator's listener (multicast scouting off)."""
    return f"zenoh://tcp/127.0.0.1:{port}?key={base}&role=station"


def _handshake(emu, client: DeviceClient) -> None:
    """Hello with no device time passing until the Identity answering it comes back (a Zenoh
    publisher drops what it puts before the far end's subscriber is known); the client then
    speaks that boot's session."""
    deadline = time.monotonic() + 10.0
    while True:
        nonce = client.hello()
        emu.step(client, 0)
        answers = [
            f.message
            for f in client.poll(timeout=0.2)
            if isinstance(f.message, Identity) and f.message.hello_nonce == nonce
        ]
        if answers:
            client.codec.bind(answers[0].boot_id)
            return
        assert time.monotonic() < deadline, "no Identity over Zenoh"


@contextmanager
def _connected_device(emulator, key_file, *extra: str) -> Iterator[tuple[Any, DeviceClient, str]]:
    """The emulator (no mocap) and a client whose routes both ways are up; yields (emu, client,
    station URI). Hellos are repeated with no device time passing until an Identity comes back:
    a Zenoh publisher drops what it puts before the far end's subscriber is known."""
    base = f"test{uuid.uuid4().hex[:8]}/1"
    emu, port, _ = _start_on_free_port(emulator, key_file, base, *extra, mocap=False)
    uri = _station_uri(port, base)
    with DeviceClient(uri, load_key(key_file)) as client:
        assert client.link.wait_matched(10.0)
        _handshake(emu, client)
        assert emu.last["uptime_us"] == 0  # the handshake took no device time
        yield emu, client, uri


def test_the_firmware_over_zenoh_arms_flies_and_times_out(emulator, key_file):
    base = f"test{uuid.uuid4().hex[:8]}/1"
    emu, port, mocap_port = _start_on_free_port(emulator, key_file, base)
    client = DeviceClient(_station_uri(port, base), load_key(key_file))
    with (
        client,
        MocapStream(
            f"zenoh://tcp/127.0.0.1:{mocap_port}?key={base}&role=monitor&rx=mocap"
        ) as mocap,
    ):
        assert client.link.wait_matched(10.0)
        deadline = time.monotonic() + 10.0
        while mocap.read(timeout=0.02) is None:  # until the mocap route is up
            assert time.monotonic() < deadline, "no mocap frame over Zenoh"
            emu.step(client, 20)
        mocap.poll()
        _handshake(emu, client)
        sequence = client.send(Arm())
        emu.step(client, 0)
        assert client.answer_to(sequence).reason is NackReason.NO_HEARTBEAT
        client.send(Heartbeat())
        for command in (Arm(), Release()):
            sequence = client.send(command)
            emu.step(client, 0)
            assert isinstance(client.answer_to(sequence), Ack)
        fly(emu, client, 0.5, CRUISE)
        fly(emu, client, 0.4, None)
        client.wait_for(
            lambda f: (
                isinstance(f.message, Telemetry)
                and f.message.watchdog is WatchdogState.SETPOINT_TIMEOUT
            ),
            what="SETPOINT_TIMEOUT telemetry",
        )
        telemetry = [f for f in client.telemetry() if f.message.state is DeviceState.RELEASED]
        flying = [f for f in telemetry if f.message.watchdog is WatchdogState.OK]
        cut = next(f for f in telemetry if f.message.watchdog is WatchdogState.SETPOINT_TIMEOUT)
        fly(emu, client, 0.2, replace(CRUISE, thrust_gf=5.0))
        samples = []
        while (sample := mocap.read(timeout=0.5)) is not None:
            samples.append(sample)
        station = MocapInput()
        for sample in samples:
            station.push(sample)
    assert flying[-1].message.thrust_gf == 10.0
    arrived_us = cut.header.timestamp_us - cut.message.setpoint_age_ms * 1000
    assert 225 <= (cut.header.timestamp_us - arrived_us) / 1000 <= 275
    # The mocap stream (60 Hz on the emulator's clock) carries the pose of the flying vehicle.
    numbers = [s.frame_number for s in samples]
    assert numbers == list(range(numbers[0], numbers[0] + len(numbers)))  # none lost, in order
    assert len(samples) >= 65  # 1.1 s of flight at 60 Hz
    assert station.pose_ned[2] < -1.0  # still in the air, NED z negative


def test_abort_latches_over_zenoh_until_reset_abort_while_disarmed(emulator, key_file):
    with _connected_device(emulator, key_file) as (emu, client, _):
        check_abort_latches_until_reset_abort(emu, client)


def test_forged_and_replayed_frames_over_zenoh_are_refused_and_counted(emulator, key_file):
    with _connected_device(emulator, key_file) as (emu, client, uri):

        @contextmanager
        def open_forger() -> Iterator[DeviceClient]:
            # A second session publishing on the device's cmd key, with no key of its own.
            with DeviceClient(f"{uri}&rx=", None) as other:
                assert other.link.wait_matched(10.0)
                yield other

        check_forged_replayed_and_corrupted_frames_are_counted(emu, client, open_forger)


def test_a_device_reboot_over_zenoh_is_visible_to_the_client(emulator, key_file):
    with _connected_device(emulator, key_file, "--reboot-at", "1.0") as (emu, client, _):
        check_reboot_is_visible(emu, client)
