"""The firmware state machine, pure and in lockstep: bytes in, bytes out, time passed in."""

from __future__ import annotations

import random

import pytest

from firmware_protocol.codec import DEVICE_MAX_PEERS, Codec, encode_frame
from firmware_protocol.messages import (
    AGE_UNKNOWN_MS,
    Abort,
    Ack,
    Arm,
    DeviceState,
    Disarm,
    Heartbeat,
    Hello,
    Identity,
    Nack,
    NackReason,
    Reject,
    Release,
    ResetAbort,
    Setpoint,
    Telemetry,
    WatchdogState,
)
from firmware_protocol.timing import TELEMETRY_PERIOD_MS
from sim_device.firmware import Firmware, FirmwareConfig

KEY = bytes(range(32))
BOOT = 0x5EED1234  # the device boot whose session these codecs speak
MS = 1000


class FakeHardware:
    """The only mock allowed: hardware. Records what the firmware drives."""

    def __init__(self) -> None:
        self.commands: list[tuple[float, float, float]] = []
        self.released = False

    def command(self, thrust_gf: float, delta_x_mm: float, delta_y_mm: float) -> None:
        self.commands.append((thrust_gf, delta_x_mm, delta_y_mm))

    def release(self) -> None:
        self.released = True

    def imu(self):
        return (0.1, 0.2, 0.3), (0.0, 0.0, 0.0)

    def battery_v(self) -> float:
        return 4.0


class Station:
    """Encodes station frames and decodes the firmware's answers."""

    def __init__(self, firmware: Firmware, key: bytes | None = KEY) -> None:
        self.firmware = firmware
        # In the session of the firmware's boot (the handshake is tested over sockets).
        self.codec = Codec(0, key, boot_id=firmware.boot_id)
        self.device = Codec(99, key, boot_id=firmware.boot_id)  # decodes what the firmware sends
        self.t_us = 1_000_000

    def send(self, message, now_us: int) -> list:
        self.t_us += 1
        data = self.codec.encode(message, timestamp_us=self.t_us)
        return self.decode(self.firmware.receive(data, now_us))

    def decode(self, frames: list[bytes]) -> list:
        return [self.device.decode(f).message for f in frames]


@pytest.fixture
def rig():
    hardware = FakeHardware()
    firmware = Firmware(FirmwareConfig(), hardware, key=KEY, boot_id=1234)
    return firmware, hardware, Station(firmware)


def _armed(rig, now_us: int = 0):
    firmware, hardware, station = rig
    station.send(Heartbeat(), now_us)
    assert isinstance(station.send(Arm(), now_us)[0], Ack)
    return firmware, hardware, station


def test_hello_is_answered_with_identity_echoing_the_nonce(rig):
    _, _, station = rig
    (identity,) = station.send(Hello(nonce=77), 0)
    assert isinstance(identity, Identity)
    assert identity.hello_nonce == 77 and identity.boot_id == 1234 and identity.device_id == 1


def test_arming_needs_a_live_station_heartbeat(rig):
    firmware, _, station = rig
    (nack,) = station.send(Arm(), 0)
    assert isinstance(nack, Nack) and nack.reason is NackReason.NO_HEARTBEAT
    station.send(Heartbeat(), 0)
    (nack,) = station.send(Arm(), 1001 * MS)  # the heartbeat is older than 1 s
    assert nack.reason is NackReason.NO_HEARTBEAT
    station.send(Heartbeat(), 1100 * MS)
    (ack,) = station.send(Arm(), 1200 * MS)
    assert isinstance(ack, Ack) and firmware.state is DeviceState.ARMED


def test_every_command_gets_ack_or_nack_with_its_sequence(rig):
    _, _, station = rig
    sequence = station.codec.next_sequence
    (answer,) = station.send(Release(), 0)
    assert isinstance(answer, Nack) and answer.reason is NackReason.NOT_ARMED
    assert answer.command_seq == sequence and answer.command_msg_id == Release.MSG_ID
    for command in (Disarm(), ResetAbort()):
        (answer,) = station.send(command, 0)
        assert isinstance(answer, Ack)  # already in the state asked for


def test_release_only_when_armed_and_the_releaser_fires(rig):
    firmware, hardware, station = _armed(rig)
    assert not hardware.released
    (ack,) = station.send(Release(), 10 * MS)
    assert isinstance(ack, Ack) and hardware.released and firmware.state is DeviceState.RELEASED
    (answer,) = station.send(Release(), 11 * MS)
    assert isinstance(answer, Ack)  # a resend after a lost Ack
    (nack,) = station.send(Arm(), 12 * MS)
    assert nack.reason is NackReason.BAD_STATE


def test_setpoints_are_clamped_and_state_dependent(rig):
    firmware, hardware, station = _armed(rig)
    (nack,) = station.send(
        Setpoint(thrust_gf=0.5, delta_x_mm=0, delta_y_mm=0, valid_for_ms=0), 1 * MS
    )
    assert nack.reason is NackReason.OUT_OF_RANGE
    beyond = Setpoint(thrust_gf=0.5, delta_x_mm=60, delta_y_mm=-99, valid_for_ms=100)
    assert station.send(beyond, 2 * MS) == []  # accepted (not acknowledged), clamped
    assert firmware.applied == (0.5, 45.0, -45.0)  # in the releaser the propeller may idle
    station.send(Release(), 3 * MS)
    station.send(Setpoint(thrust_gf=0.5, delta_x_mm=10, delta_y_mm=0, valid_for_ms=100), 4 * MS)
    assert firmware.applied == (1.0, 10.0, 0.0)  # flying minimum 1 gf
    station.send(Setpoint(thrust_gf=30, delta_x_mm=10, delta_y_mm=0, valid_for_ms=100), 5 * MS)
    assert firmware.applied == (15.0, 10.0, 0.0) and hardware.commands[-1] == (15.0, 10.0, 0.0)


def test_setpoints_are_refused_while_disarmed(rig):
    firmware, hardware, station = rig
    station.send(Heartbeat(), 0)
    (nack,) = station.send(Setpoint(thrust_gf=5, delta_x_mm=0, delta_y_mm=0, valid_for_ms=100), 0)
    assert nack.reason is NackReason.NOT_ARMED
    assert firmware.applied == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("valid_for_ms", [60, 250, 1000])
def test_watchdog_cuts_thrust_when_the_setpoint_expires(rig, valid_for_ms):
    firmware, _, station = _armed(rig)
    station.send(Release(), 0)
    station.send(Setpoint(thrust_gf=8, delta_x_mm=5, delta_y_mm=5, valid_for_ms=valid_for_ms), 0)
    expiry_ms = min(valid_for_ms, 250)
    for t_ms in range(0, 400, 5):
        if t_ms % 100 == 0:
            station.send(Heartbeat(), t_ms * MS)
        firmware.tick(t_ms * MS)
        expired = t_ms >= expiry_ms
        assert firmware.watchdog is (
            WatchdogState.SETPOINT_TIMEOUT if expired else WatchdogState.OK
        ), t_ms
        assert firmware.applied == ((0.0, 0.0, 0.0) if expired else (8.0, 5.0, 5.0))
    assert firmware.state is DeviceState.RELEASED  # stays armed, resumes on the next setpoint
    station.send(Setpoint(thrust_gf=3, delta_x_mm=0, delta_y_mm=0, valid_for_ms=100), 400 * MS)
    assert firmware.watchdog is WatchdogState.OK and firmware.applied == (3.0, 0.0, 0.0)


def test_link_loss_is_failsafe_and_disarms(rig):
    firmware, _, station = _armed(rig)
    station.send(Release(), 0)
    for t_ms in range(0, 1000, 25):
        station.send(Setpoint(thrust_gf=8, delta_x_mm=0, delta_y_mm=0, valid_for_ms=100), t_ms * MS)
        firmware.tick(t_ms * MS)
    assert firmware.watchdog is WatchdogState.OK
    firmware.tick(1000 * MS)
    assert firmware.watchdog is WatchdogState.OK  # exactly 1 s: still within
    firmware.tick(1001 * MS)
    assert firmware.watchdog is WatchdogState.LINK_LOST
    assert firmware.state is DeviceState.DISARMED and firmware.applied == (0.0, 0.0, 0.0)
    station.send(Heartbeat(), 1100 * MS)
    assert firmware.watchdog is WatchdogState.OK and firmware.state is DeviceState.DISARMED


def test_abort_latches_until_reset_abort(rig):
    firmware, _, station = _armed(rig)
    station.send(Release(), 0)
    station.send(Setpoint(thrust_gf=8, delta_x_mm=0, delta_y_mm=0, valid_for_ms=200), 0)
    (ack,) = station.send(Abort(), 1 * MS)
    assert isinstance(ack, Ack) and firmware.state is DeviceState.ABORTED
    assert firmware.applied == (0.0, 0.0, 0.0)
    setpoint = Setpoint(thrust_gf=8, delta_x_mm=0, delta_y_mm=0, valid_for_ms=200)
    for message in (Arm(), Release(), Disarm(), setpoint):
        (nack,) = station.send(message, 2 * MS)
        assert nack.reason is NackReason.ABORTED, message
    assert isinstance(station.send(Abort(), 3 * MS)[0], Ack)
    assert firmware.state is DeviceState.ABORTED and firmware.applied == (0.0, 0.0, 0.0)
    assert isinstance(station.send(ResetAbort(), 4 * MS)[0], Ack)
    assert firmware.state is DeviceState.DISARMED
    assert isinstance(station.send(Arm(), 5 * MS)[0], Ack)
    (nack,) = station.send(ResetAbort(), 6 * MS)
    assert nack.reason is NackReason.BAD_STATE


def test_device_messages_sent_to_the_device_are_unknown_commands(rig):
    _, _, station = rig
    (nack,) = station.send(Ack(command_msg_id=1, command_seq=2), 0)
    assert nack.reason is NackReason.UNKNOWN_COMMAND


def test_refused_frames_are_counted_by_reason_in_telemetry(rig):
    firmware, _, station = rig
    good = station.codec.encode(Heartbeat(), timestamp_us=5)
    assert firmware.receive(good, 0) == []
    firmware.receive(good, 0)  # replayed
    wrong_key = Codec(0, bytes(32), boot_id=firmware.boot_id)
    firmware.receive(wrong_key.encode(Arm(), timestamp_us=6), 0)  # another vehicle's key
    firmware.receive(Codec(0).encode(Arm(), timestamp_us=7), 0)  # unsigned
    corrupted = bytearray(station.codec.encode(Arm(), timestamp_us=8))
    corrupted[20] ^= 0xFF
    firmware.receive(bytes(corrupted), 0)
    firmware.receive(b"RG", 0)
    firmware.receive(b"\x00" * 400, 0)
    wrong_version = bytearray(good)
    wrong_version[2] = 9
    firmware.receive(bytes(wrong_version), 0)
    telemetry = firmware.telemetry(0)
    expected = {
        Reject.REPLAY: 1,
        Reject.BAD_TAG: 1,
        Reject.UNSIGNED: 1,
        Reject.CRC_MISMATCH: 1,
        Reject.TOO_SHORT: 1,
        Reject.TOO_LONG: 1,
        Reject.BAD_VERSION: 1,
    }
    for reason in Reject:
        assert telemetry.rejected(reason) == expected.get(reason, 0), reason
    assert firmware.state is DeviceState.DISARMED


def test_random_bytes_never_crash_the_firmware(rig):
    firmware, _, station = rig
    rng = random.Random(4)
    valid = [station.codec.encode(m, timestamp_us=9) for m in (Arm(), Heartbeat(), Hello())]
    for _ in range(3000):
        data = bytearray(rng.choice(valid))
        for _ in range(rng.randint(0, 4)):
            data[rng.randrange(len(data))] = rng.randrange(256)
        if rng.random() < 0.2:
            data = bytearray(rng.randbytes(rng.randint(0, 200)))
        firmware.receive(bytes(data), 0)
    assert sum(firmware.rejected) > 2500


def test_periodic_output_heartbeat_10hz_telemetry_50hz(rig):
    firmware, _, station = rig
    station.send(Heartbeat(), 0)
    messages = []
    for t_ms in range(0, 1000, 5):
        messages += station.decode(firmware.tick(t_ms * MS))
    telemetry = [m for m in messages if isinstance(m, Telemetry)]
    heartbeats = [m for m in messages if isinstance(m, Heartbeat)]
    assert len(telemetry) == 1000 // TELEMETRY_PERIOD_MS == 50 and len(heartbeats) == 10
    assert heartbeats[1].echo_delay_us == 100 * MS  # held the station's heartbeat for 100 ms
    assert (
        telemetry[0].setpoint_age_ms == AGE_UNKNOWN_MS
        and telemetry[100 // TELEMETRY_PERIOD_MS].heartbeat_age_ms == 100
    )


def test_unsigned_firmware_refuses_signed_frames():
    firmware = Firmware(FirmwareConfig(), FakeHardware(), key=None, boot_id=1)
    signed = encode_frame(Arm(), sender_id=0, sequence=1, timestamp_us=1, key=KEY, boot_id=BOOT)
    firmware.receive(signed, 0)
    assert firmware.telemetry(0).rejected(Reject.BAD_TAG) == 1


def test_ages_saturate_at_unknown_after_65_535_s(rig):
    firmware, _, station = rig
    station.send(Heartbeat(), 0)
    assert firmware.telemetry(65_534_999).heartbeat_age_ms == 65_534
    assert firmware.telemetry(65_535_000).heartbeat_age_ms == AGE_UNKNOWN_MS


def test_a_full_sender_table_refuses_new_senders_as_the_esp32_does(rig):
    firmware, _, _ = rig
    for sender_id in range(10, 10 + DEVICE_MAX_PEERS + 1):
        codec = Codec(sender_id, KEY, boot_id=firmware.boot_id)
        firmware.receive(codec.encode(Heartbeat(), timestamp_us=1_000), 0)
    assert firmware.telemetry(0).rejected(Reject.TOO_MANY_SENDERS) == 1


def test_a_session_recorded_before_a_reboot_moves_nothing_after_it():
    """A firmware built on the C API starts each boot with an empty sender table; what binds a
    command to the boot is the session key (firmware_protocol/session.py), not the table."""
    before = Firmware(FirmwareConfig(), FakeHardware(), key=KEY, boot_id=1111)
    station = Station(before)
    recorded = []
    for message in (Heartbeat(), Arm(), Release()):
        station.t_us += 1
        recorded.append(station.codec.encode(message, timestamp_us=station.t_us))
        before.receive(recorded[-1], 0)
    assert before.state is DeviceState.RELEASED
    hardware = FakeHardware()
    after = Firmware(FirmwareConfig(), hardware, key=KEY, boot_id=2222)  # rebooted
    for frame in recorded:
        assert after.receive(frame, 0) == []
    assert after.state is DeviceState.DISARMED and not hardware.released
    assert after.telemetry(0).rejected(Reject.BAD_TAG) == 3
    assert set(hardware.commands) == {(0.0, 0.0, 0.0)}  # the propeller never turned
