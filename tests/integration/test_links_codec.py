"""Links with a Codec: Frames in, rejections counted by reason, over UDP and Zenoh."""

from __future__ import annotations

import socket
import time
import uuid

import pytest

from comms import NoPeerError, open_link
from firmware_protocol.codec import Codec, Frame
from firmware_protocol.messages import Abort, Arm, Setpoint
from tests.integration.conftest import free_tcp_port

KEY = bytes(range(32))
BOOT = 7  # the device boot whose session both ends speak
SETPOINT = Setpoint(thrust_gf=12.5, delta_x_mm=-3.0, delta_y_mm=4.0, valid_for_ms=250)


def _wait(predicate, timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate() and time.monotonic() < deadline:
        time.sleep(0.005)


def test_a_child_process_echoes_setpoints_as_frames(echo_child):
    child = echo_child("udp://127.0.0.1:0", "--codec", "2")
    station = Codec(1)
    with open_link(f"udp://127.0.0.1:0?peer=127.0.0.1:{child.port}", codec=station) as link:
        for i in range(20):
            link.send(station.encode(SETPOINT, timestamp_us=1_000 + i))
            frame = link.recv(timeout=5.0)
            assert isinstance(frame, Frame)
            assert frame.message == SETPOINT
            assert (frame.header.sender_id, frame.header.sequence) == (2, i)
        link.send(station.encode(Abort(), timestamp_us=5_000))
        code, _, _ = child.finish()
    assert code == 0
    snap = link.stats.snapshot()
    assert (snap.frames_received, snap.lost, snap.rejected_total) == (20, 0, 0)


def test_bad_datagrams_are_counted_by_reason_and_never_delivered():
    device_codec = Codec(9, key=KEY, boot_id=BOOT)
    with open_link("udp://127.0.0.1:0", codec=device_codec) as device:
        port = device.local_address[1]
        signed, unsigned = Codec(1, key=KEY, boot_id=BOOT), Codec(1)
        good = signed.encode(SETPOINT, timestamp_us=10)
        corrupt = bytearray(signed.encode(SETPOINT, timestamp_us=20))
        corrupt[-20] ^= 0xFF
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as attacker:
            attacker.bind(("127.0.0.1", 0))
            for datagram in (
                b"\x00" * 40,
                b"x",
                bytes(corrupt),
                unsigned.encode(Arm(), timestamp_us=30),
            ):
                attacker.sendto(datagram, ("127.0.0.1", port))
            _wait(lambda: device.stats.snapshot().rejected_total == 4)
            # Nothing valid arrived, so the device still has nobody to reply to.
            with pytest.raises(NoPeerError):
                device.send(b"reply")
            attacker.sendto(good, ("127.0.0.1", port))
            attacker.sendto(good, ("127.0.0.1", port))  # replayed
            frame = device.recv(timeout=5.0)
            _wait(lambda: device.stats.snapshot().rejected_total == 5)
            device.send(b"reply")
            assert attacker.recvfrom(100)[0] == b"reply"
    assert frame.message == SETPOINT and frame.header.signed
    assert device.recv(timeout=0) is None
    snap = device.stats.snapshot()
    assert snap.rejected == {
        "BAD_MAGIC": 1,
        "TOO_SHORT": 1,
        "CRC_MISMATCH": 1,
        "UNSIGNED": 1,
        "REPLAY": 1,
    }
    assert (snap.frames_received, snap.duplicates) == (1, 1)


def test_reordered_frames_are_refused_as_replays_and_seen_as_reordered():
    with open_link("udp://127.0.0.1:0", codec=Codec(9)) as device:
        port = device.local_address[1]
        sender = Codec(1)
        frames = [sender.encode(SETPOINT, timestamp_us=100 + i) for i in range(5)]
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            for index in (0, 2, 1, 4):
                tx.sendto(frames[index], ("127.0.0.1", port))
            _wait(lambda: device.stats.snapshot().per_sender.get("1", {}).get("received") == 4)
        snap = device.stats.snapshot()
    assert snap.frames_received == 3
    assert snap.rejected == {"REPLAY": 1}
    assert (snap.reordered, snap.lost) == (1, 1)


def test_signed_frames_over_zenoh_between_two_sessions():
    key = f"codec{uuid.uuid4().hex[:8]}/1"
    port = free_tcp_port()
    station_codec, device_codec = Codec(1, key=KEY, boot_id=BOOT), Codec(7, key=KEY, boot_id=BOOT)
    with (
        open_link(
            f"zenoh://?key={key}&listen=tcp/127.0.0.1:{port}", codec=station_codec
        ) as station,
        open_link(
            f"zenoh://tcp/127.0.0.1:{port}?key={key}&role=device", codec=device_codec
        ) as device,
    ):
        assert station.wait_matched(10.0) and device.wait_matched(10.0)
        station.send(station_codec.encode(SETPOINT, timestamp_us=1))
        frame = device.recv(timeout=5.0)
        assert (frame.message, frame.header.sender_id) == (SETPOINT, 1)
        device.send(Codec(7).encode(Arm(), timestamp_us=2))  # unsigned: the station refuses it
        device.send(device_codec.encode(Arm(), timestamp_us=3))
        frame = station.recv(timeout=5.0)
        assert (frame.message, frame.header.sender_id) == (Arm(), 7)
        assert station.stats.snapshot().rejected == {"UNSIGNED": 1}


def test_an_oversized_datagram_is_refused_as_too_long_not_truncated_into_a_frame():
    """The link reads at most MAX_FRAME_BYTES + 1 bytes when it decodes; a longer datagram that
    begins with a valid frame must still be refused (TOO_LONG), never accepted as that frame."""
    from firmware_protocol.codec import MAX_FRAME_BYTES

    with open_link("udp://127.0.0.1:0", codec=Codec(9, key=KEY, boot_id=BOOT)) as device:
        port = device.local_address[1]
        sender = Codec(1, key=KEY, boot_id=BOOT)
        good = sender.encode(SETPOINT, timestamp_us=10)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            for size in (MAX_FRAME_BYTES + 1, 4000):
                tx.sendto(good + bytes(size - len(good)), ("127.0.0.1", port))
            _wait(lambda: device.stats.snapshot().rejected_total == 2)
            tx.sendto(good, ("127.0.0.1", port))
            frame = device.recv(timeout=5.0)
    assert frame is not None and frame.header.sequence == 0
    assert device.stats.snapshot().rejected == {"TOO_LONG": 2}
