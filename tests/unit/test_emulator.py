"""The emulator core in-process (lockstep through `advance_to`/`receive`, no sockets)."""

from __future__ import annotations

import numpy as np

from firmware_protocol.codec import Codec
from firmware_protocol.messages import Arm, DeviceState, Heartbeat, Release, Setpoint
from sim_device.emulator import Emulator
from sim_device.faults import FaultConfig, LinkFaults
from sim_device.firmware import FirmwareConfig
from sim_device.mocap import MocapEmulatorConfig
from sim_device.world import World
from station.params.vehicle import load_vehicle
from station.simulation.winds import wind_field

KEY = bytes(range(32))
PARAMS = load_vehicle("rgblimp-q")


def _emulator(seed: int, faults: FaultConfig | None = None) -> Emulator:
    world = World(
        PARAMS,
        wind=wind_field("headwind-0.5", seed),
        mocap=MocapEmulatorConfig(),
        seed=seed,
        start_altitude_m=1.5,
    )
    return Emulator(
        world=world,
        firmware_config=FirmwareConfig(),
        key=KEY,
        faults=faults or FaultConfig(),
        seed=seed,
    )


def _station(emulator: Emulator) -> Codec:
    """A station codec in the session of the emulator's boot (the handshake is tested with
    sockets in tests/integration)."""
    return Codec(0, KEY, boot_id=emulator.firmware.boot_id)


def _fly(emulator: Emulator, seconds: float) -> np.ndarray:
    station = _station(emulator)
    t_us = 0

    def send(message) -> None:
        emulator.receive(station.encode(message, timestamp_us=t_us + 1), t_us)

    send(Heartbeat())
    send(Arm())
    send(Release())
    for k in range(round(seconds / 0.025)):
        t_us = k * 25_000
        if k % 4 == 0:
            send(Heartbeat())
        send(Setpoint(thrust_gf=10.0, delta_x_mm=15.0, delta_y_mm=5.0, valid_for_ms=250))
        emulator.advance_to(t_us + 25_000)
    return emulator.world.plant.state


def test_same_seed_same_flight_and_the_plant_moves():
    a, b = _fly(_emulator(1), 1.5), _fly(_emulator(1), 1.5)
    assert np.array_equal(a, b)
    assert a[0] > 0.3 and a[6] > 0.2  # moved forward, flying forward
    c = _fly(_emulator(2), 1.5)
    assert not np.array_equal(a, c)  # another turbulence and mocap noise draw


def test_mocap_frames_are_exposed_at_60_hz_of_emulator_time():
    emulator = _emulator(3)
    _fly(emulator, 1.0)
    assert emulator.world.mocap.frames_captured == 61  # frames 0..60 at t = k / 60 s ≤ 1 s


def test_a_scheduled_reboot_restarts_the_firmware_mid_flight():
    emulator = _emulator(4, FaultConfig(reboot_at_s=(0.5,)))
    first = emulator.firmware.boot_id
    state = _fly(emulator, 1.0)
    assert emulator.boots == 2 and emulator.firmware.boot_id != first
    assert emulator.uptime_us == 500_000
    assert emulator.firmware.state is DeviceState.DISARMED  # the station never re-armed it
    assert not emulator.world.plant.held and state[2] < 0  # still gliding


def test_uplink_latency_runs_on_emulator_time():
    emulator = _emulator(5, FaultConfig(uplink=LinkFaults(latency_ms=40.0)))
    station = _station(emulator)
    emulator.receive(station.encode(Heartbeat(), timestamp_us=1), 0)
    emulator.receive(station.encode(Arm(), timestamp_us=2), 0)
    emulator.advance_to(39_000)
    assert emulator.firmware.state is DeviceState.DISARMED
    emulator.advance_to(40_000)
    assert emulator.firmware.state is DeviceState.ARMED
