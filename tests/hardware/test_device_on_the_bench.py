"""Read-only checks of a real ESP32 on the bench: identity, telemetry, refusals.

Run with `python -m pytest tests/hardware --hardware`, the vehicle powered and on the network:
    RGBLIMP_DEVICE_URI=udp://0.0.0.0:47001?peer=192.0.2.10:47000   (the station side's link)
    RGBLIMP_KEY_FILE=/path/to/vehicle.key
Nothing here arms the vehicle or turns the propeller.
"""

from __future__ import annotations

import os
import time

import pytest

from firmware_protocol.codec import Codec
from firmware_protocol.keys import load_key
from firmware_protocol.messages import DeviceState, Heartbeat, Reject, Telemetry
from firmware_protocol.timing import TELEMETRY_PERIOD_MS
from tests.integration.device_client import DeviceClient

pytestmark = pytest.mark.hardware


@pytest.fixture
def device():
    uri, key_file = os.environ.get("RGBLIMP_DEVICE_URI"), os.environ.get("RGBLIMP_KEY_FILE")
    if not uri or not key_file:
        pytest.fail("set RGBLIMP_DEVICE_URI and RGBLIMP_KEY_FILE to the vehicle's link and key")
    with DeviceClient(uri, load_key(key_file)) as client:
        yield client


def test_device_answers_hello_with_its_identity(device):
    identity = device.identity(device.hello(), timeout=3.0)
    assert identity.protocol_version >= 1 and identity.boot_id != 0


def test_device_streams_telemetry_at_its_rate_and_is_disarmed(device):
    device.identity(device.hello(), timeout=3.0)
    start = time.monotonic()
    while time.monotonic() - start < 2.0:
        device.send(Heartbeat())
        device.poll(timeout=0.1)
    frames = [f for f in device.telemetry() if isinstance(f.message, Telemetry)]
    stamps = [f.header.timestamp_us for f in frames]
    assert len(frames) >= 2
    period_ms = (stamps[-1] - stamps[0]) / 1000 / (len(stamps) - 1)
    assert period_ms == pytest.approx(TELEMETRY_PERIOD_MS, rel=0.2)
    assert frames[-1].message.state is DeviceState.DISARMED


def test_device_refuses_and_counts_an_unsigned_frame(device):
    device.identity(device.hello(), timeout=3.0)
    device.send(Heartbeat())
    before = device.wait_for(lambda f: isinstance(f.message, Telemetry), 3.0, "telemetry")
    device.send_raw(Codec(7, None).encode(Heartbeat(), timestamp_us=1))  # no key: unsigned
    time.sleep(0.2)
    device.send(Heartbeat())
    after = device.wait_for(lambda f: isinstance(f.message, Telemetry), 3.0, "telemetry")
    assert after.message.rejected(Reject.UNSIGNED) == before.message.rejected(Reject.UNSIGNED) + 1
