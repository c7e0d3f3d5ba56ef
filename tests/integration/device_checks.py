"""Checks of the device emulator's firmware behaviour shared by the UDP and Zenoh integration tests.

Each check takes a running lockstep emulator (`EmulatorProcess`) and a connected `DeviceClient`,
whatever the transport, so that the same assertions run over real UDP and over real Zenoh.
Timing is judged on the device's own clock (telemetry timestamps), never by sleeping.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from contextlib import AbstractContextManager

from firmware_protocol.codec import Codec
from firmware_protocol.keys import generate_key
from firmware_protocol.messages import (
    Abort,
    Ack,
    Arm,
    DeviceState,
    Disarm,
    Heartbeat,
    Identity,
    Nack,
    NackReason,
    Reject,
    Release,
    ResetAbort,
    Setpoint,
    Telemetry,
)
from firmware_protocol.timing import TELEMETRY_PERIOD_MS
from tests.integration.device_client import DeviceClient, EmulatorProcess
from tests.integration.emulator_fixtures import fly

CRUISE = Setpoint(thrust_gf=10.0, delta_x_mm=20.0, delta_y_mm=-5.0, valid_for_ms=100)


def connect(
    emu: EmulatorProcess, client: DeviceClient, step_ms: float = 0, attempts: int = 20
) -> Identity:
    """The session handshake in lockstep: Hello, `step_ms` of device time (a link with latency
    needs some), the Identity answering it (the client binds); Hello again if it was lost."""
    for _ in range(attempts):
        nonce = client.hello()
        emu.step(client, step_ms)
        try:
            return client.identity(nonce, timeout=0.3)
        except AssertionError:
            continue
    raise AssertionError(f"no Identity answering {attempts} Hellos")


def command(emu: EmulatorProcess, client: DeviceClient, message) -> Ack | Nack:
    """Send a discrete command, let the device handle it (no time passes), return its answer."""
    sequence = client.send(message)
    emu.step(client, 0)
    return client.answer_to(sequence)


def arm_and_release(emu: EmulatorProcess, client: DeviceClient) -> None:
    client.send(Heartbeat())
    assert isinstance(command(emu, client, Arm()), Ack)
    assert isinstance(command(emu, client, Release()), Ack)


def latest_telemetry(emu: EmulatorProcess, client: DeviceClient) -> Telemetry:
    """The telemetry the device sent in the last telemetry period of the latest step.

    Waits for it: under load the newest frames may still be on their way when the step returns,
    and an older frame would describe the device before that step.
    """
    since_us = emu.last["uptime_us"] - TELEMETRY_PERIOD_MS * 1000
    deadline = time.monotonic() + 5.0
    client.poll(timeout=0.05)
    while True:
        recent = [f for f in client.telemetry() if f.header.timestamp_us >= since_us]
        if recent:
            return recent[-1].message
        assert time.monotonic() < deadline, f"no telemetry stamped at or after {since_us} us"
        client.poll(timeout=0.05)


def check_abort_latches_until_reset_abort(emu: EmulatorProcess, client: DeviceClient) -> None:
    """In flight, Abort latches: setpoints and commands are refused until ResetAbort."""
    arm_and_release(emu, client)
    fly(emu, client, 0.2, CRUISE)
    assert isinstance(command(emu, client, Abort()), Ack)
    setpoint_seq = client.send(CRUISE)
    emu.step(client, 50)
    assert client.answer_to(setpoint_seq).reason is NackReason.ABORTED
    for message in (Arm(), Release(), Disarm()):
        client.send(Heartbeat())
        answer = command(emu, client, message)
        assert isinstance(answer, Nack) and answer.reason is NackReason.ABORTED
    telemetry = latest_telemetry(emu, client)
    assert telemetry.state is DeviceState.ABORTED and telemetry.thrust_gf == 0.0
    assert isinstance(command(emu, client, ResetAbort()), Ack)
    emu.step(client, 25)
    assert latest_telemetry(emu, client).state is DeviceState.DISARMED
    client.send(Heartbeat())
    assert isinstance(command(emu, client, Arm()), Ack)


def check_forged_replayed_and_corrupted_frames_are_counted(
    emu: EmulatorProcess,
    client: DeviceClient,
    open_forger: Callable[[], AbstractContextManager[DeviceClient]],
) -> None:
    """Replayed, forged (wrong key), unsigned and corrupted frames are refused and counted.

    `open_forger()` gives a second, connected client on its own socket/session (no key of its
    own) that injects a forged frame and re-sends a captured one: both are refused too.
    """
    client.send(Heartbeat())
    arm = client.encode(Arm())
    client.send_raw(arm)
    emu.step(client, 0)
    assert isinstance(command(emu, client, Disarm()), Ack)
    client.send_raw(arm)  # replayed: must not arm again
    # Another vehicle's key, the right boot: the tag cannot verify.
    forged = Codec(0, generate_key(), boot_id=client.codec.boot_id).encode(Arm(), timestamp_us=1)
    client.send_raw(forged)
    client.send_raw(Codec(0).encode(Arm(), timestamp_us=2))  # unsigned
    corrupted = bytearray(client.encode(Heartbeat()))
    corrupted[-20] ^= 0x01
    client.send_raw(bytes(corrupted))
    # A forger elsewhere is refused and does not steal the telemetry.
    with open_forger() as other:
        other.send_raw(forged)
        other.send_raw(arm)  # the captured bytes once more, from another sender
        # Before the station sends again, the device still answers the station, not the forger.
        emu.request(op="step", dt_ms=50, after_datagrams=client.sent + other.sent)
        assert latest_telemetry(emu, client).state is DeviceState.DISARMED
        other.poll(timeout=0.1)
        assert not other.telemetry(), "a replayed frame redirected the telemetry to its sender"
        forger_sent = other.sent
    client.send(Heartbeat())
    emu.request(op="step", dt_ms=50, after_datagrams=client.sent + forger_sent)
    telemetry = latest_telemetry(emu, client)
    assert telemetry.rejected(Reject.REPLAY) == 2
    assert telemetry.rejected(Reject.BAD_TAG) == 2
    assert telemetry.rejected(Reject.UNSIGNED) == 1
    assert telemetry.rejected(Reject.CRC_MISMATCH) == 1
    assert telemetry.state is DeviceState.DISARMED


def check_reboot_is_visible(emu: EmulatorProcess, client: DeviceClient) -> tuple[int, int]:
    """The emulator reboots 1.0 s in (`--reboot-at 1.0`) while flying: the rebooted device
    ignores the client's frames of the old session (it counts them BAD_TAG) and talks to nobody
    until a Hello; the client sees a new boot id (after its Hello), the device's sequence
    restart and the state back to DISARMED.

    Returns (first boot id, new boot id).
    """
    first_boot = emu.ready["boot_id"]
    arm_and_release(emu, client)
    fly(emu, client, 1.2, CRUISE)
    client.poll(timeout=0.2)
    assert emu.last["boot_id"] != first_boot
    before = client.telemetry()[-1]  # the last frame accepted from the first boot
    assert before.message.state is DeviceState.RELEASED
    assert before.header.timestamp_us > 900_000  # flying until the reboot, nothing after it
    nonce = client.hello()
    emu.step(client, 0)
    identity = client.identity(nonce)
    assert identity.boot_id == emu.last["boot_id"]
    seen = len(client.frames)
    fly(emu, client, 0.1, CRUISE)
    client.poll(timeout=0.2)
    after = [f for f in client.frames[seen:] if isinstance(f.message, Telemetry)]
    assert after, "no telemetry accepted after the reboot"
    assert after[-1].message.state is DeviceState.DISARMED
    assert after[0].header.sequence < min(200, before.header.sequence)  # counting from 0 again
    assert after[-1].header.timestamp_us < 400_000  # uptime restarted
    return first_boot, identity.boot_id
