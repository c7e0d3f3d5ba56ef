"""Fixtures and flight helpers shared by the device-emulator integration tests."""

from __future__ import annotations

import pytest

from comms import open_link
from firmware_protocol import truth_wire
from firmware_protocol.keys import generate_key, write_key
from firmware_protocol.messages import Heartbeat, Setpoint
from tests.integration.device_client import DeviceClient, EmulatorProcess


@pytest.fixture
def key_file(tmp_path):
    path = tmp_path / "vehicle.key"
    write_key(path, generate_key())
    return path


@pytest.fixture
def emulator():
    """Start emulator processes; every one is ended (killed if need be) after the test."""
    processes: list[EmulatorProcess] = []

    def start(*args: str) -> EmulatorProcess:
        process = EmulatorProcess(*args)
        processes.append(process)
        return process

    yield start
    for process in processes:
        process.kill()


@pytest.fixture
def truth_link():
    """A UDP socket receiving the emulator's ground-truth records."""
    link = open_link("udp://127.0.0.1:0", queue_size=8192)
    yield link
    link.close()


def truth_records(link) -> list[dict]:
    records = []
    while (data := link.recv(timeout=0.2 if not records else 0.05)) is not None:
        records.append(truth_wire.decode(data))
    return records


def fly(
    emu: EmulatorProcess,
    client: DeviceClient,
    seconds: float,
    setpoint: Setpoint | None,
    *,
    heartbeats: bool = True,
    period_ms: int = 25,
) -> None:
    """Lockstep: each period a setpoint (if any), a heartbeat every 100 ms, then a step."""
    for k in range(round(seconds * 1000 / period_ms)):
        if heartbeats and k % (100 // period_ms) == 0:
            client.send(Heartbeat())
        if setpoint is not None:
            client.send(setpoint)
        emu.step(client, period_ms)
