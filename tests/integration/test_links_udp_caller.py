"""UDP links read in the caller's thread (``receiver=caller``): real sockets on 127.0.0.1.

The same promises as with the receive thread (two processes, reply to the last valid sender,
rejections counted by reason, latest mode, timeouts, close wakes a blocked reader), and the
caller mode's own: no receive thread, the kernel buffer as the queue with its drops counted.
"""

from __future__ import annotations

import socket
import sys
import threading
import time

import pytest

from comms import LinkOpenError, LinkUriError, NoPeerError, open_link
from firmware_protocol.codec import Codec, Frame
from firmware_protocol.messages import Abort, Arm, Setpoint
from tests.integration.conftest import echo_and_quit, free_tcp_port

KEY = bytes(range(32))
BOOT = 7  # the device boot whose session both ends speak
SETPOINT = Setpoint(thrust_gf=12.5, delta_x_mm=-3.0, delta_y_mm=4.0, valid_for_ms=250)


def _rx_threads() -> list[str]:
    return [t.name for t in threading.enumerate() if t.name.startswith("link-rx")]


def test_the_uri_option_selects_the_caller_and_no_receive_thread_runs():
    before = _rx_threads()
    with open_link("udp://127.0.0.1:0?receiver=caller") as link:
        assert link.receiver == "caller"
        assert _rx_threads() == before
    # The URI overrides what the program asks for, both ways.
    with open_link("udp://127.0.0.1:0?receiver=thread", receiver="caller") as link:
        assert link.receiver == "thread"
    with open_link("udp://127.0.0.1:0", receiver="caller") as link:
        assert link.receiver == "caller"


def test_a_bad_receiver_is_refused_and_zenoh_has_no_caller_receiver():
    with pytest.raises(LinkUriError, match="receiver='inline'"):
        open_link("udp://127.0.0.1:0?receiver=inline")
    with pytest.raises(LinkOpenError, match="UDP links only"):
        open_link(
            f"zenoh://?key=caller/1&listen=tcp/127.0.0.1:{free_tcp_port()}", receiver="caller"
        )


def test_two_processes_echo_datagrams_with_both_ends_read_by_their_callers(echo_child):
    child = echo_child("udp://127.0.0.1:0?receiver=caller")
    with open_link(f"udp://127.0.0.1:0?peer=127.0.0.1:{child.port}&receiver=caller") as link:
        child_stats = echo_and_quit(link, child)
    assert child_stats["frames_received"] == 51
    assert child_stats["frames_sent"] == 50
    assert link.stats.snapshot().frames_received == 50


def test_two_processes_echo_signed_setpoints_as_frames(echo_child):
    child = echo_child("udp://127.0.0.1:0?receiver=caller", "--codec", "2")
    station = Codec(1)
    uri = f"udp://127.0.0.1:0?peer=127.0.0.1:{child.port}&receiver=caller"
    with open_link(uri, codec=station) as link:
        for i in range(20):
            link.send(station.encode(SETPOINT, timestamp_us=1_000 + i))
            frame = link.recv(timeout=5.0)
            assert isinstance(frame, Frame)
            assert (frame.message, frame.header.sender_id, frame.header.sequence) == (
                SETPOINT,
                2,
                i,
            )
        link.send(station.encode(Abort(), timestamp_us=5_000))
        code, _, err = child.finish()
    assert code == 0, err
    snap = link.stats.snapshot()
    assert (snap.frames_received, snap.lost, snap.rejected_total) == (20, 0, 0)


def test_rejections_are_counted_by_reason_and_the_reply_goes_to_the_last_valid_sender():
    with open_link(
        "udp://127.0.0.1:0?receiver=caller", codec=Codec(9, key=KEY, boot_id=BOOT)
    ) as device:
        port = device.local_address[1]
        signed, unsigned = Codec(1, key=KEY, boot_id=BOOT), Codec(1)
        good = signed.encode(SETPOINT, timestamp_us=10)
        corrupt = bytearray(signed.encode(SETPOINT, timestamp_us=20))
        corrupt[-20] ^= 0xFF
        with (
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as attacker,
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as station,
        ):
            attacker.bind(("127.0.0.1", 0))
            station.bind(("127.0.0.1", 0))
            bad = (b"\x00" * 40, b"x", bytes(corrupt), unsigned.encode(Arm(), timestamp_us=30))
            for datagram in bad:
                attacker.sendto(datagram, ("127.0.0.1", port))
            assert device.recv(timeout=0.2) is None  # every one read and refused
            with pytest.raises(NoPeerError):
                device.send(b"reply")
            station.sendto(good, ("127.0.0.1", port))
            attacker.sendto(good, ("127.0.0.1", port))  # replayed from elsewhere
            frame = device.recv(timeout=5.0)
            assert device.recv(timeout=0.2) is None
            device.send(b"reply")  # to the sender of the last accepted frame, not the replayer
            assert station.recvfrom(100)[0] == b"reply"
    assert frame.message == SETPOINT and frame.header.signed
    snap = device.stats.snapshot()
    assert snap.rejected == {
        "BAD_MAGIC": 1,
        "TOO_SHORT": 1,
        "CRC_MISMATCH": 1,
        "UNSIGNED": 1,
        "REPLAY": 1,
    }
    assert (snap.frames_received, snap.duplicates) == (1, 1)


def test_latest_mode_returns_the_newest_valid_frame_and_counts_the_rest_dropped():
    sender = Codec(1)
    with (
        open_link("udp://127.0.0.1:0?receiver=caller", codec=Codec(9), recv_mode="latest") as rx,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx,
    ):
        port = rx.local_address[1]
        for i in range(5):
            tx.sendto(sender.encode(SETPOINT, timestamp_us=100 + i), ("127.0.0.1", port))
        tx.sendto(b"junk after the newest, long enough to be a frame" * 2, ("127.0.0.1", port))
        _wait_pending(rx)
        time.sleep(0.05)  # loopback delivers at once; this only leaves room for a busy machine
        assert rx.recv(timeout=0).header.sequence == 4
        assert rx.recv(timeout=0) is None
        tx.sendto(sender.encode(SETPOINT, timestamp_us=200), ("127.0.0.1", port))
        assert rx.recv(timeout=5.0).header.sequence == 5
        snap = rx.stats.snapshot()
    assert (snap.dropped, snap.frames_received, snap.rejected) == (4, 6, {"BAD_MAGIC": 1})


def _wait_pending(link, timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while not link.pending() and time.monotonic() < deadline:
        time.sleep(0.005)


def test_queue_mode_keeps_order_and_counts_what_the_full_kernel_buffer_dropped():
    if not sys.platform.startswith("linux"):
        pytest.skip("drop counts come from Linux's SO_MEMINFO")
    sent = 3000
    with (
        open_link("udp://127.0.0.1:0?receiver=caller") as rx,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx,
    ):
        port = rx.local_address[1]
        assert rx.pending() == 0
        for i in range(sent):  # far more than the socket buffer holds: the kernel drops some
            tx.sendto(i.to_bytes(4, "little") + bytes(1000), ("127.0.0.1", port))
        _wait_pending(rx)
        assert rx.pending() == 1
        got = []
        while (item := rx.recv(timeout=0.2)) is not None:
            got.append(int.from_bytes(item[:4], "little"))
        # The snapshot reads the kernel's count itself: no later datagram is needed to report it.
        drained = rx.stats.snapshot()
        tx.sendto(b"last", ("127.0.0.1", port))
        assert rx.recv(timeout=5.0) == b"last"
        snap = rx.stats.snapshot()
    assert got == sorted(got) and got[0] == 0
    assert drained.frames_received + drained.dropped == sent
    assert snap.dropped == drained.dropped > 0
    assert snap.frames_received + snap.dropped == sent + 1
    # Closing took the kernel's last count and stopped reading it; later snapshots still work.
    assert rx.stats.snapshot().dropped == snap.dropped


def test_a_fixed_peer_link_counts_what_it_reads_and_its_drops_in_both_modes():
    sender = Codec(1)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        tx.bind(("127.0.0.1", 0))
        peer = f"peer=127.0.0.1:{tx.getsockname()[1]}"
        with (
            open_link(f"udp://127.0.0.1:0?{peer}&receiver=caller", codec=Codec(9)) as rx,
            open_link(f"udp://127.0.0.1:0?{peer}&receiver=caller") as raw,
        ):
            for i in range(3):
                tx.sendto(sender.encode(SETPOINT, timestamp_us=10 + i), rx.local_address)
            tx.sendto(b"", rx.local_address)  # an empty datagram is refused, not skipped
            tx.sendto(b"", raw.local_address)  # and raw, it is an item like any other
            assert [rx.recv(timeout=5.0).header.sequence for _ in range(3)] == [0, 1, 2]
            assert rx.recv(timeout=0.5) is None
            assert raw.recv(timeout=5.0) == b""
            rx.send(b"reply")  # to the fixed peer
            assert tx.recv(64) == b"reply"
            snap, raw_snap = rx.stats.snapshot(), raw.stats.snapshot()
    assert (snap.frames_received, snap.frames_sent, snap.rejected) == (3, 1, {"TOO_SHORT": 1})
    assert snap.per_sender == {
        "1": {"received": 3, "lost": 0, "reordered": 0, "duplicates": 0, "restarts": 0}
    }
    assert (raw_snap.frames_received, raw_snap.per_sender, raw_snap.dropped) == (1, {}, 0)


def test_a_second_reader_waits_for_the_first_and_both_get_a_datagram():
    with (
        open_link("udp://127.0.0.1:0?receiver=caller") as rx,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx,
    ):
        got: list = []
        readers = [threading.Thread(target=lambda: got.append(rx.recv(5.0))) for _ in range(2)]
        for reader in readers:
            reader.start()
        for payload in (b"one", b"two"):
            tx.sendto(payload, rx.local_address)
        for reader in readers:
            reader.join(10.0)
    assert sorted(got) == [b"one", b"two"]
