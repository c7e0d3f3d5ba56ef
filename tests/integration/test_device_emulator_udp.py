"""The device emulator as a separate process, a test client over real UDP on 127.0.0.1, lockstep.

Timing is judged on the device's own clock (telemetry timestamps and ages), never by sleeping.
"""

from __future__ import annotations

from dataclasses import replace

from firmware_protocol.keys import load_key
from firmware_protocol.messages import (
    Ack,
    Arm,
    DeviceState,
    Heartbeat,
    Nack,
    NackReason,
    Release,
    Setpoint,
    WatchdogState,
)
from tests.integration.device_checks import (
    CRUISE,
    arm_and_release,
    check_abort_latches_until_reset_abort,
    check_forged_replayed_and_corrupted_frames_are_counted,
    check_reboot_is_visible,
    command,
    connect,
    latest_telemetry,
)
from tests.integration.device_client import DeviceClient
from tests.integration.emulator_fixtures import emulator, fly, key_file, truth_link, truth_records

__all__ = ["emulator", "key_file", "truth_link"]  # fixtures used by name


def _start(emulator, key_file, *extra: str, handshake: bool = True):
    emu = emulator("--listen", "udp://127.0.0.1:0", "--key", str(key_file), "--lockstep", *extra)
    client = DeviceClient(f"udp://127.0.0.1:0?peer=127.0.0.1:{emu.port}", load_key(key_file))
    if handshake:
        connect(emu, client)
    return emu, client


def test_hello_identity_and_arming_refused_without_heartbeat(emulator, key_file):
    emu, client = _start(emulator, key_file, "--device-id", "7", handshake=False)
    with client:
        nonce = client.hello()
        emu.step(client, 0)
        identity = client.identity(nonce)
        assert identity.device_id == 7 and identity.boot_id == emu.ready["boot_id"]
        nack = command(emu, client, Arm())
        assert isinstance(nack, Nack) and nack.reason is NackReason.NO_HEARTBEAT
        emu.step(client, 100)
        assert latest_telemetry(emu, client).state is DeviceState.DISARMED
        assert latest_telemetry(emu, client).watchdog is WatchdogState.LINK_LOST
        client.send(Heartbeat())
        assert isinstance(command(emu, client, Arm()), Ack)
        emu.step(client, 50)
        assert latest_telemetry(emu, client).state is DeviceState.ARMED
    code, summary = emu.stop()
    assert code == 0 and summary["stopped"]


def test_setpoints_move_the_plant_after_release(emulator, key_file, truth_link):
    port = truth_link.local_address[1]
    emu, client = _start(emulator, key_file, "--truth", f"udp://127.0.0.1:0?peer=127.0.0.1:{port}")
    with client:
        client.send(Heartbeat())
        assert isinstance(command(emu, client, Arm()), Ack)
        fly(emu, client, 0.5, CRUISE)  # armed, still in the releaser
        held = truth_records(truth_link)
        assert all(r["held"] for r in held) and held[-1]["p_ned_m"] == held[0]["p_ned_m"]
        assert held[-1]["thrust_gf"] > 9.0  # the propeller spun up in the releaser
        assert isinstance(command(emu, client, Release()), Ack)
        fly(emu, client, 2.0, CRUISE)
        flying = truth_records(truth_link)
        beyond = Setpoint(thrust_gf=40.0, delta_x_mm=80.0, delta_y_mm=-80.0, valid_for_ms=100)
        fly(emu, client, 0.1, beyond)
        telemetry = latest_telemetry(emu, client)
    assert not flying[-1]["held"]
    assert flying[-1]["p_ned_m"][0] - flying[0]["p_ned_m"][0] > 0.3  # forward, metres
    assert flying[-1]["delta_x_mm"] > 19.0 and flying[-1]["delta_y_mm"] < -4.0  # actuator lag
    assert telemetry.state is DeviceState.RELEASED and telemetry.watchdog is WatchdogState.OK
    assert (telemetry.thrust_gf, telemetry.delta_x_mm, telemetry.delta_y_mm) == (15.0, 45.0, -45.0)
    assert abs(telemetry.pitch_rad) > 1e-3  # the IMU sees the flight


def test_watchdog_engages_250_ms_after_the_last_setpoint(emulator, key_file, truth_link):
    port = truth_link.local_address[1]
    emu, client = _start(emulator, key_file, "--truth", f"udp://127.0.0.1:0?peer=127.0.0.1:{port}")
    with client:
        arm_and_release(emu, client)
        fly(emu, client, 0.5, CRUISE)
        fly(emu, client, 0.5, replace(CRUISE, valid_for_ms=1000))  # the watchdog caps it at 250
        fly(emu, client, 0.5, None)  # heartbeats go on, setpoints stop
        client.poll(timeout=0.2)
        telemetry = client.telemetry()
    running = [f for f in telemetry if f.message.state is DeviceState.RELEASED]
    last_ok = max(i for i, f in enumerate(running) if f.message.watchdog is WatchdogState.OK)
    before, after = running[last_ok], running[last_ok + 1]
    assert after.message.watchdog is WatchdogState.SETPOINT_TIMEOUT
    # On the device's clock: when the last setpoint arrived, and when the watchdog showed.
    arrived_us = after.header.timestamp_us - after.message.setpoint_age_ms * 1000
    engaged_ms = (after.header.timestamp_us - arrived_us) / 1000
    assert 250 - 25 <= engaged_ms <= 250 + 25, engaged_ms
    assert (before.header.timestamp_us - arrived_us) / 1000 < 250
    assert (after.message.thrust_gf, after.message.delta_x_mm, after.message.delta_y_mm) == (
        0,
        0,
        0,
    )
    # The truth (10 ms resolution) agrees: cut within one control period of 250 ms.
    cut = next(r for r in truth_records(truth_link) if r["watchdog"] == "SETPOINT_TIMEOUT")
    assert 250 <= (cut["uptime_us"] - arrived_us) / 1000 <= 250 + 10


def test_link_loss_is_failsafe_and_reported(emulator, key_file):
    emu, client = _start(emulator, key_file)
    with client:
        arm_and_release(emu, client)
        fly(emu, client, 0.3, CRUISE)
        fly(emu, client, 1.2, CRUISE, heartbeats=False)
        telemetry = latest_telemetry(emu, client)
        assert telemetry.watchdog is WatchdogState.LINK_LOST
        assert telemetry.state is DeviceState.DISARMED and telemetry.thrust_gf == 0.0
        assert telemetry.heartbeat_age_ms > 1000


def test_abort_latches_until_reset_abort_while_disarmed(emulator, key_file):
    emu, client = _start(emulator, key_file)
    with client:
        check_abort_latches_until_reset_abort(emu, client)


def test_forged_replayed_and_corrupted_frames_are_refused_and_counted(emulator, key_file):
    emu, client = _start(emulator, key_file)

    def open_forger() -> DeviceClient:  # another socket, no key
        return DeviceClient(f"udp://127.0.0.1:0?peer=127.0.0.1:{emu.port}", None)

    with client:
        check_forged_replayed_and_corrupted_frames_are_counted(emu, client, open_forger)


def test_a_device_reboot_is_visible_to_the_client(emulator, key_file, truth_link):
    port = truth_link.local_address[1]
    emu, client = _start(
        emulator,
        key_file,
        "--reboot-at",
        "1.0",
        "--truth",
        f"udp://127.0.0.1:0?peer=127.0.0.1:{port}",
    )
    with client:
        first_boot, new_boot = check_reboot_is_visible(emu, client)
    records = truth_records(truth_link)
    assert {r["boot_id"] for r in records} == {first_boot, new_boot}
    assert not records[-1]["held"]  # the vehicle kept flying (gliding) through the reboot
