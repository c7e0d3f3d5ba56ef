"""Link URI parsing: the forms comms.uri documents, and clear errors for everything else."""

from __future__ import annotations

import pytest

from comms import LinkUriError, open_link, parse_uri
from comms.uri import UdpSpec, ZenohSpec


def test_udp_with_and_without_peer():
    spec = parse_uri("udp://0.0.0.0:47000?peer=10.0.0.7:47001")
    assert spec == UdpSpec(
        "udp://0.0.0.0:47000?peer=10.0.0.7:47001", "0.0.0.0", 47000, ("10.0.0.7", 47001)
    )
    assert parse_uri("udp://[::1]:0").host == "::1"
    assert parse_uri("udp://127.0.0.1:0").peer is None


def test_zenoh_station_defaults():
    spec = parse_uri("zenoh://tcp/127.0.0.1:7447?key=rgblimp/1")
    assert isinstance(spec, ZenohSpec)
    assert spec.connect == ("tcp/127.0.0.1:7447",)
    assert spec.listen == ()
    assert (spec.tx_key, spec.rx_key) == ("rgblimp/1/cmd", "rgblimp/1/telemetry")
    assert spec.mode == "peer"
    assert spec.multicast is False
    assert (spec.lowlatency, spec.shared_memory) == (False, False)
    tuned = parse_uri("zenoh://tcp/127.0.0.1:7447?key=rgblimp/1&lowlatency=1&shm=1")
    assert (tuned.lowlatency, tuned.shared_memory) == (True, True)


def test_zenoh_device_role_listen_and_overrides():
    spec = parse_uri(
        "zenoh://?key=rgblimp/7&role=device&listen=tcp/127.0.0.1:7447,tcp/127.0.0.1:7448"
        "&connect=tcp/10.0.0.1:7447&mode=router&express=0&ring=16&congestion=block"
    )
    assert (spec.tx_key, spec.rx_key) == ("rgblimp/7/telemetry", "rgblimp/7/cmd")
    assert spec.listen == ("tcp/127.0.0.1:7447", "tcp/127.0.0.1:7448")
    assert spec.connect == ("tcp/10.0.0.1:7447",)
    assert (spec.mode, spec.express, spec.ring_capacity) == ("router", False, 16)
    assert spec.congestion == "block"
    custom = parse_uri("zenoh://tcp/127.0.0.1:7447?key=fleet/2&tx=up&rx=down")
    assert (custom.tx_key, custom.rx_key) == ("fleet/2/up", "fleet/2/down")


def test_a_monitor_may_watch_every_vehicle():
    spec = parse_uri("zenoh://tcp/127.0.0.1:7447?key=rgblimp/*&role=monitor&mode=client")
    assert (spec.tx_key, spec.rx_key) == (None, "rgblimp/*/telemetry")


@pytest.mark.parametrize(
    ("uri", "fragment"),
    [
        ("127.0.0.1:47000", "expected 'udp://"),
        ("tcp://127.0.0.1:1", "unknown scheme 'tcp'"),
        ("udp://127.0.0.1", "not HOST:PORT"),
        ("udp://127.0.0.1:70000", "not 0..65535"),
        ("udp://127.0.0.1:x", "not 0..65535"),
        ("udp://127.0.0.1:0?peer=1.2.3.4", "peer '1.2.3.4' is not HOST:PORT"),
        ("udp://127.0.0.1:0?peer=1.2.3.4:0", "peer port must not be 0"),
        ("udp://127.0.0.1:0?per=1.2.3.4:5", "unknown option(s) per"),
        ("zenoh://tcp/127.0.0.1:7447", "missing key="),
        ("zenoh://?key=rgblimp/1", "no endpoint"),
        ("zenoh://tcp/127.0.0.1:7447?key=rgblimp/1&role=pilot", "role='pilot'"),
        ("zenoh://tcp/127.0.0.1:7447?key=rgblimp/1&mode=mesh", "mode='mesh'"),
        ("zenoh://tcp/127.0.0.1:7447?key=rgblimp/*", "reserved chunk '*'"),
        ("zenoh://tcp/127.0.0.1:7447?key=rgblimp//1", "empty or reserved chunk"),
        ("zenoh://127.0.0.1:7447?key=rgblimp/1", "not PROTO/ADDRESS"),
        ("zenoh://?key=rgblimp/1&listen=7447", "listen endpoint '7447'"),
        ("zenoh://?key=rgblimp/1&listen=tcp/127.0.0.1:1&mode=client", "mode=client needs"),
        ("zenoh://tcp/127.0.0.1:1?key=rgblimp/1&tx=&rx=", "neither tx nor rx"),
        ("zenoh://tcp/127.0.0.1:1?key=rgblimp/1&ring=0", "ring='0'"),
        ("zenoh://tcp/127.0.0.1:1?key=rgblimp/1&congestion=wait", "congestion='wait'"),
        ("zenoh://tcp/127.0.0.1:1?key=rgblimp/1&retry=maybe", "retry='maybe'"),
        ("zenoh://tcp/127.0.0.1:1?key=a&key=b", "'key' given 2 times"),
        ("zenoh://tcp/127.0.0.1:1?key=rgblimp/1&scouting=1", "unknown option(s) scouting"),
    ],
)
def test_bad_uris_are_refused_with_the_uri_and_the_reason(uri, fragment):
    with pytest.raises(LinkUriError) as caught:
        open_link(uri)
    assert fragment in str(caught.value)
    assert repr(uri) in str(caught.value)
