"""The station's device session against a scripted device on a real UDP socket on 127.0.0.1.

The device here is a Codec and a socket driven by the test: it answers Hello with Identity,
drops what the test tells it to, and acknowledges. It checks the session rules of
firmware_protocol/session.py from the station's side (nothing but Hello before an Identity
answers its nonce) and the retries of discrete commands (until Ack or Nack, or 10 attempts).
"""

from __future__ import annotations

import socket
import time

import pytest

from firmware_protocol.codec import Codec, DecodeError
from firmware_protocol.messages import (
    Ack,
    Capability,
    Heartbeat,
    Hello,
    Identity,
    Reject,
    Release,
    Setpoint,
)
from firmware_protocol.timing import COMMAND_ATTEMPTS, COMMAND_RETRY_MS
from station.runtime.device_session import DeviceSession

KEY = bytes(range(7, 39))
BOOT = 0xC0DE5EED


class ScriptedDevice:
    """A device socket: decodes what the station sends, answers as the test scripts."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.01)
        self.codec = Codec(1, KEY, boot_id=BOOT)
        self.received: list = []
        self.station: tuple | None = None

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def read(self) -> list:
        """Every frame that arrived (decoded), oldest first."""
        frames = []
        while True:
            try:
                data, self.station = self.sock.recvfrom(2048)
            except TimeoutError:
                break
            try:
                frames.append(self.codec.decode(data))
            except DecodeError as exc:
                frames.append(exc.reason)
        self.received += frames
        return frames

    def send(self, message) -> None:
        assert self.station is not None
        self.sock.sendto(self.codec.encode(message, timestamp_us=time.time_ns() // 1000),
                         self.station)  # fmt: skip

    def identity(self, nonce: int) -> Identity:
        return Identity(
            device_id=1, firmware_version=1, protocol_version=2,
            capabilities=int(Capability.SIGNING), boot_id=BOOT, hello_nonce=nonce,
        )  # fmt: skip


@pytest.fixture
def rig():
    device = ScriptedDevice()
    session = DeviceSession(f"udp://127.0.0.1:0?peer=127.0.0.1:{device.port}", KEY)
    yield session, device
    session.close()
    device.sock.close()


def _run(session: DeviceSession, device: ScriptedDevice, seconds: float, answer) -> list:
    """The station's loop for `seconds`: retries and receives; `answer(frame)` scripts the device.
    Returns every command outcome."""
    outcomes, end = [], time.monotonic() + seconds
    while time.monotonic() < end:
        now = time.monotonic()
        outcomes += session.retry(now)
        for frame in device.read():
            answer(frame)
        _, answered = session.receive(time.monotonic())
        outcomes += answered
        time.sleep(0.005)
    return outcomes


def _handshake(session: DeviceSession, device: ScriptedDevice) -> None:
    def answer(frame) -> None:
        if not isinstance(frame, Reject) and isinstance(frame.message, Hello):
            device.send(device.identity(frame.message.nonce))

    session.heartbeat(time.monotonic())  # before the session: not sent
    session.send_setpoint(Setpoint(10.0, 0.0, 0.0, valid_for_ms=100))
    _run(session, device, 0.3, answer)
    assert session.bound and session.identity is not None
    assert session.identity.boot_id == BOOT
    kinds = {type(f.message) for f in device.received if not isinstance(f, Reject)}
    assert kinds == {Hello}, "nothing but Hello before the Identity answering it"
    assert session.refused["setpoint before the session"] == 1


def test_nothing_but_hello_goes_before_the_identity_answering_its_nonce(rig):
    session, device = rig
    _handshake(session, device)
    session.heartbeat(time.monotonic())
    assert any(isinstance(f.message, Heartbeat) for f in device.read())


def test_an_identity_answering_another_hello_binds_nothing(rig):
    session, device = rig
    session.retry(time.monotonic())  # sends Hello(nonce)
    (hello,) = device.read()
    device.send(device.identity((hello.message.nonce + 1) & 0xFFFFFFFF))  # a recording, say
    time.sleep(0.02)
    session.receive(time.monotonic())
    assert not session.bound and session.identity is None


def test_a_frame_of_the_session_before_it_is_bound_is_counted_not_rejected(rig):
    session, device = rig
    session.retry(time.monotonic())  # sends Hello(nonce)
    (hello,) = device.read()
    # The device's Identity answered an earlier Hello (so binds nothing), then its session runs.
    device.send(device.identity((hello.message.nonce + 1) & 0xFFFFFFFF))
    device.send(Heartbeat(echo_sequence=0, echo_timestamp_us=0, echo_delay_us=0))
    time.sleep(0.02)
    session.receive(time.monotonic())
    assert not session.bound
    assert session.refused["frame before the session"] == 1
    assert session.link.stats.snapshot().rejected_total == 0, "the handshake's race, not an attack"

    def answer(frame) -> None:
        if not isinstance(frame, Reject) and isinstance(frame.message, Hello):
            device.send(device.identity(frame.message.nonce))

    _run(session, device, 1.5, answer)  # the next Hello (its retry period), answered
    assert session.bound
    device.send(Heartbeat(echo_sequence=0, echo_timestamp_us=0, echo_delay_us=0))
    time.sleep(0.02)
    frames, _ = session.receive(time.monotonic())
    assert any(isinstance(f.message, Heartbeat) for f in frames), "bound: the session's frames pass"
    assert session.refused["frame before the session"] == 1


def test_a_release_whose_frames_are_lost_is_retried_until_its_ack(rig):
    session, device = rig
    _handshake(session, device)
    dropped = []

    def lossy(frame) -> None:
        if not isinstance(frame, Reject) and isinstance(frame.message, Release):
            if len(dropped) < 5:  # the first five Release frames are lost on the radio
                dropped.append(frame)
                return
            device.send(Ack(command_msg_id=frame.header.msg_id, command_seq=frame.header.sequence))

    session.command(Release(), time.monotonic())
    outcomes = _run(session, device, 1.6, lossy)
    assert [o.detail for o in outcomes] == ["Release acknowledged"]
    assert len(dropped) == 5


def test_a_command_never_answered_is_reported_after_every_attempt(rig):
    session, device = rig
    _handshake(session, device)
    session.command(Release(), time.monotonic())
    seconds = COMMAND_ATTEMPTS * COMMAND_RETRY_MS / 1000 + 0.3
    outcomes = _run(session, device, seconds, lambda frame: None)
    releases = [
        f for f in device.received if not isinstance(f, Reject) and isinstance(f.message, Release)
    ]
    assert len(releases) == COMMAND_ATTEMPTS
    assert [(o.name, o.accepted) for o in outcomes] == [("Release", False)]
    assert outcomes[0].detail == f"Release unanswered after {COMMAND_ATTEMPTS} attempts"


def test_frames_lost_on_the_way_show_in_the_link_stats(rig):
    session, device = rig
    _handshake(session, device)
    before = session.link.stats.snapshot().lost
    for n in range(10):
        frame = device.codec.encode(Heartbeat(), timestamp_us=time.time_ns() // 1000)
        if n % 2 == 0 or n == 9:  # frames 1, 3, 5, 7 lost on the radio
            device.sock.sendto(frame, device.station)
    time.sleep(0.05)
    session.receive(time.monotonic())
    stats = session.link.stats.snapshot()
    assert stats.lost - before == 4, stats
