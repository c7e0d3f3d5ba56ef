"""The device emulator process and a test client over real Zenoh sessions on 127.0.0.1.

Both sessions use explicit endpoints (the emulator listens, the client connects), multicast
scouting off, a key prefix of their own; every session is closed by the fixtures.
"""

from __future__ import annotations

import time
import uuid
from dataclasses import replace

from firmware_protocol.keys import load_key
from firmware_protocol.messages import (
    Ack,
    Arm,
    DeviceState,
    Heartbeat,
    NackReason,
    Release,
    Setpoint,
    Telemetry,
    WatchdogState,
)
from station.mocap_input import MocapInput
from station.mocap_stream import MocapStream
from tests.integration.conftest import free_tcp_port
from tests.integration.device_client import DeviceClient
from tests.integration.emulator_fixtures import emulator, fly, key_file

__all__ = ["emulator", "key_file"]  # fixtures used by name

CRUISE = Setpoint(thrust_gf=10.0, delta_x_mm=20.0, delta_y_mm=0.0, valid_for_ms=1000)


def _start_on_free_port(emulator, key_file, base: str):
    for _ in range(5):
        port, mocap_port = free_tcp_port(), free_tcp_port()
        listen = f"zenoh://?key={base}&role=device&listen=tcp/127.0.0.1:{port}"
        # Its own session and listener: Zenoh peers do not route between two other peers.
        mocap = f"zenoh://?key={base}&role=device&tx=mocap&rx=&listen=tcp/127.0.0.1:{mocap_port}"
        try:
            emu = emulator(
                "--listen", listen, "--key", str(key_file), "--lockstep", "--mocap", mocap
            )
        except RuntimeError as exc:
            if "in use" in str(exc):
                continue
            raise
        return emu, port, mocap_port
    raise AssertionError("no free port for the emulator's Zenoh listener")


def test_the_firmware_over_zenoh_arms_flies_and_times_out(emulator, key_file):
    base = f"test{uuid.uuid4().hex[:8]}/1"
    emu, port, mocap_port = _start_on_free_port(emulator, key_file, base)
    client = DeviceClient(f"zenoh://tcp/127.0.0.1:{port}?key={base}", load_key(key_file))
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
