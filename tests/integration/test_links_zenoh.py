"""Zenoh links over real sessions on 127.0.0.1: two processes, a router process, open errors."""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import time
import uuid

import pytest

from comms import LinkOpenError, LinkSendError, open_link
from tests.integration.conftest import (
    ROOT,
    echo_and_quit,
    exchange_until_echo,
    free_tcp_port,
    start_with_free_port,
)


def _key() -> str:
    # A key of our own, so parallel test runs on the same machine never hear each other.
    return f"test{uuid.uuid4().hex[:8]}/1"


def test_a_child_process_echoes_frames_over_zenoh(echo_child):
    key = _key()
    ports: list[int] = []

    def listen_uri(port: int) -> str:
        ports.append(port)
        return f"zenoh://?key={key}&role=device&listen=tcp/127.0.0.1:{port}"

    child = start_with_free_port(echo_child, listen_uri)
    with open_link(f"zenoh://tcp/127.0.0.1:{ports[-1]}?key={key}") as station:
        assert station.wait_matched(10.0)
        assert exchange_until_echo(station, b"warm-up") == b"warm-up"
        while station.recv(timeout=0.2) is not None:
            pass  # further warm-up echoes
        child_stats = echo_and_quit(station, child)
    assert child_stats["frames_received"] >= 51


def test_stations_and_vehicles_meet_through_a_router_process():
    router, errors = None, ""
    for _ in range(5):
        port = free_tcp_port()
        router = subprocess.Popen(
            [sys.executable, "-m", "station.cli", "zenoh-router", "--json",
             "--listen", f"tcp/127.0.0.1:{port}"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
        )  # fmt: skip
        readable, _, _ = select.select([router.stdout], [], [], 20.0)
        line = router.stdout.readline() if readable else ""
        if line:
            break
        router.kill()  # the port was taken meanwhile (it exited), or it hung: try another
        errors = router.communicate()[1]
    assert line, f"the router never started: {errors}"
    assert json.loads(line)["listen"] == [f"tcp/127.0.0.1:{port}"]
    base = f"zenoh://tcp/127.0.0.1:{port}?mode=client"
    one, two = _key(), _key()
    try:
        with (
            open_link(f"{base}&key={one}") as station_1,
            open_link(f"{base}&key={one}&role=device") as vehicle_1,
            open_link(f"{base}&key={two}") as station_2,
            open_link(f"{base}&key={two}&role=device") as vehicle_2,
            open_link(f"{base}&key={one}&role=monitor") as dashboard,
        ):
            for station, vehicle, name in (
                (station_1, vehicle_1, b"1"),
                (station_2, vehicle_2, b"2"),
            ):
                assert station.wait_matched(10.0) and vehicle.wait_matched(10.0)
                station.send(b"cmd for " + name)
                assert vehicle.recv(timeout=5.0) == b"cmd for " + name
            vehicle_1.send(b"telemetry 1")
            assert station_1.recv(timeout=5.0) == b"telemetry 1"
            assert dashboard.recv(timeout=5.0) == b"telemetry 1"
            assert station_2.recv(timeout=0.2) is None
            assert vehicle_2.recv(timeout=0) is None
            with pytest.raises(LinkSendError, match="only receives"):
                dashboard.send(b"x")
    finally:
        router.send_signal(signal.SIGTERM)
        router.communicate(timeout=20)
    assert router.returncode == 0


def test_an_unreachable_endpoint_fails_promptly_naming_the_uri():
    uri = f"zenoh://tcp/127.0.0.1:{free_tcp_port()}?key={_key()}&connect_timeout_ms=300"
    start = time.monotonic()
    with pytest.raises(LinkOpenError) as caught:
        open_link(uri)
    assert repr(uri) in str(caught.value)
    assert time.monotonic() - start < 10.0


def test_retry_opens_at_once_and_connects_when_the_peer_appears():
    key = _key()
    port = free_tcp_port()
    with open_link(f"zenoh://tcp/127.0.0.1:{port}?key={key}&retry=1") as station:
        assert not station.matched()
        with open_link(f"zenoh://?key={key}&role=device&listen=tcp/127.0.0.1:{port}") as device:
            assert station.wait_matched(15.0)
            station.send(b"late hello")
            assert device.recv(timeout=5.0) == b"late hello"


def test_listening_on_a_taken_port_fails_naming_the_uri():
    key = _key()
    port = free_tcp_port()
    with open_link(f"zenoh://?key={key}&listen=tcp/127.0.0.1:{port}"):
        uri = f"zenoh://?key={key}&role=device&listen=tcp/127.0.0.1:{port}"
        with pytest.raises(LinkOpenError, match="in use") as caught:
            open_link(uri)
        assert repr(uri) in str(caught.value)


def test_closing_a_zenoh_link_is_idempotent_and_prompt():
    link = open_link(f"zenoh://?key={_key()}&listen=tcp/127.0.0.1:{free_tcp_port()}")
    try:
        start = time.monotonic()
        link.close()
        link.close()
    finally:
        link.close()
    assert time.monotonic() - start < 5.0
    assert link.session.is_closed()
    assert link.recv(timeout=None) is None
    assert os.getpid()


def test_session_config_applies_the_latency_settings():
    """lowlatency selects Zenoh's LowLatency transport (which needs QoS off); shm can be off."""
    from comms.zenoh_link import session_config

    fast = session_config("peer", ["tcp/127.0.0.1:0"], [], lowlatency=True, shared_memory=False)
    assert fast.get_json("transport/unicast/lowlatency") == "true"
    assert fast.get_json("transport/unicast/qos/enabled") == "false"
    assert fast.get_json("transport/shared_memory/enabled") == "false"
    plain = session_config("router", ["tcp/127.0.0.1:0"], [])
    assert plain.get_json("transport/unicast/lowlatency") == "false"
