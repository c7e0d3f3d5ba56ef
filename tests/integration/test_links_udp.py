"""UDP links over real sockets on 127.0.0.1: two processes, peer rules, receive modes, errors."""

from __future__ import annotations

import socket
import threading
import time

import pytest

from comms import LinkClosedError, LinkOpenError, LinkSendError, NoPeerError, open_link
from tests.integration.conftest import echo_and_quit


def _wait_received(link, count: int, timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while link.stats.snapshot().frames_received < count and time.monotonic() < deadline:
        time.sleep(0.005)


def test_a_child_process_echoes_datagrams_back(echo_child):
    child = echo_child("udp://127.0.0.1:0")
    with open_link(f"udp://127.0.0.1:0?peer=127.0.0.1:{child.port}") as link:
        child_stats = echo_and_quit(link, child)
    assert child_stats["frames_received"] == 51
    assert child_stats["frames_sent"] == 50
    assert link.stats.snapshot().frames_sent == 51


def test_without_peer_the_link_replies_to_the_last_sender():
    with open_link("udp://127.0.0.1:0") as device:
        port = device.local_address[1]
        with pytest.raises(NoPeerError, match="no peer"):
            device.send(b"too early")
        with (
            open_link(f"udp://127.0.0.1:0?peer=127.0.0.1:{port}") as first,
            open_link(f"udp://127.0.0.1:0?peer=127.0.0.1:{port}") as second,
        ):
            first.send(b"from first")
            assert device.recv(timeout=5.0) == b"from first"
            device.send(b"to first")
            assert first.recv(timeout=5.0) == b"to first"
            second.send(b"from second")
            assert device.recv(timeout=5.0) == b"from second"
            device.send(b"to second")
            assert second.recv(timeout=5.0) == b"to second"
            assert first.recv(timeout=0.1) is None


def test_a_full_queue_drops_the_oldest_and_counts_it():
    with open_link("udp://127.0.0.1:0", queue_size=3) as rx:
        port = rx.local_address[1]
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            for i in range(10):
                tx.sendto(bytes([i]), ("127.0.0.1", port))
        _wait_received(rx, 10)
        got = [rx.recv(timeout=0) for _ in range(4)]
        assert got == [bytes([7]), bytes([8]), bytes([9]), None]
        assert rx.stats.snapshot().dropped == 7


def test_latest_mode_keeps_only_the_newest_item():
    with open_link("udp://127.0.0.1:0", recv_mode="latest") as rx:
        port = rx.local_address[1]
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            for i in range(5):
                tx.sendto(bytes([i]), ("127.0.0.1", port))
            _wait_received(rx, 5)
            assert rx.recv(timeout=0) == bytes([4])
            assert rx.recv(timeout=0) is None
            tx.sendto(b"next", ("127.0.0.1", port))
            assert rx.recv(timeout=5.0) == b"next"
        assert rx.stats.snapshot().dropped == 4


@pytest.mark.parametrize("receiver", ["thread", "caller"])
def test_recv_returns_none_after_the_timeout(receiver):
    with open_link("udp://127.0.0.1:0", receiver=receiver) as rx:
        start = time.monotonic()
        assert rx.recv(timeout=0.05) is None
        assert time.monotonic() - start >= 0.05


@pytest.mark.parametrize("receiver", ["thread", "caller"])
def test_close_wakes_a_reader_blocked_without_timeout(receiver):
    link = open_link("udp://127.0.0.1:0", receiver=receiver)
    got = []
    reader = threading.Thread(target=lambda: got.append(link.recv(timeout=None)))
    reader.start()
    time.sleep(0.05)
    link.close()
    reader.join(5.0)
    assert not reader.is_alive()
    assert got == [None]


@pytest.mark.parametrize("receiver", ["thread", "caller"])
def test_close_is_idempotent_and_wakes_a_waiting_reader(receiver):
    link = open_link("udp://127.0.0.1:0", receiver=receiver)
    with link:
        pass
    link.close()
    assert link.closed
    assert link.recv(timeout=None) is None
    with pytest.raises(LinkClosedError):
        link.send(b"x")


def test_a_datagram_the_socket_refuses_raises_naming_the_uri():
    with open_link("udp://127.0.0.1:0?peer=127.0.0.1:9") as link:
        with pytest.raises(LinkSendError, match="udp://127.0.0.1:0") as caught:
            link.send(bytes(70_000))
        assert "70000 bytes" in str(caught.value)
        assert link.stats.snapshot().frames_sent == 0


def test_binding_a_taken_port_fails_naming_the_uri():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        uri = f"udp://127.0.0.1:{taken.getsockname()[1]}"
        with pytest.raises(LinkOpenError, match="udp://127.0.0.1"):
            open_link(uri)


def test_an_unresolvable_host_fails_naming_the_uri():
    with pytest.raises(LinkOpenError, match="no-such-host.invalid"):
        open_link("udp://no-such-host.invalid:0")
