"""Link URIs: parse and validate `udp://` and `zenoh://` addresses into plain specs.

UDP
    ``udp://HOST:PORT[?peer=HOST:PORT&receiver=thread|caller]``

    Bind a UDP socket on HOST:PORT (PORT 0 picks a free port; IPv6 as ``[::1]``). With ``peer``
    every `send` goes to that address; without it the link replies to the last sender whose
    datagram was valid (decoded without rejection when a Codec is given, any datagram otherwise)
    and `send` before that raises `NoPeerError`. Example: the station ``udp://0.0.0.0:0?peer=10.0.0.7:47000``,
    the device (or sim_device) ``udp://0.0.0.0:47000``.

    ``receiver`` chooses who reads the socket (see `comms.link`, "Threads"): ``thread`` (a
    receive thread of the link's own) or ``caller`` (`recv` reads it in the calling thread:
    no thread hand-over per frame, the lowest latency for a single reader). Given in the URI it
    overrides the ``receiver=`` the program passes to `open_link`.

Zenoh
    ``zenoh://[ENDPOINT][?key=BASE&role=...&mode=...&listen=...&connect=...&tx=...&rx=...]``

    One Zenoh session with explicit endpoints; multicast scouting is OFF unless ``multicast=1``,
    so a session talks only to the endpoints written in the URI.

    ==================  ===========================================================================
    ENDPOINT            optional Zenoh locator to connect to, e.g. ``tcp/127.0.0.1:7447``
    key=BASE            required; the vehicle's key prefix, e.g. ``rgblimp/1`` (a ``*`` is allowed
                        only on a receive-only link, e.g. a dashboard watching ``rgblimp/*``)
    role=               ``station`` (default: publishes ``BASE/cmd``, subscribes
                        ``BASE/telemetry``), ``device`` (the reverse), ``monitor`` (subscribes
                        telemetry, sends nothing)
    tx=, rx=            override the key suffixes; an empty value means "none" (``tx=`` = no
                        publisher, `send` raises)
    mode=               ``peer`` (default), ``client`` (through a router) or ``router``
    listen=, connect=   Zenoh endpoints, comma separated or repeated; ENDPOINT joins ``connect``
    connect_timeout_ms= how long open waits to reach a ``connect`` endpoint (default 2000); open
                        fails with the URI in the message when none answers
    retry=1             instead of failing, open at once and keep trying to connect in background
    multicast=1         enable multicast scouting (off by default)
    express=0           batch publications (default 1: each frame sent at once, lowest latency)
    congestion=         ``drop`` (default: a frame that meets a full queue is dropped, the sender
                        never stalls; right for setpoints) or ``block`` (wait for room; Zenoh
                        takes the transport down after its wait_before_close, so still bounded)
    ring=N              capacity of the Zenoh receive ring (default 256; oldest dropped when full)
    lowlatency=1        use Zenoh's LowLatency transport (default 0: the standard transport). It
                        writes each message on the link from the sending thread instead of going
                        through the transmit queue and its thread, and needs QoS off, so Zenoh
                        priorities are not kept; a peer without it (e.g. a plain zenohd) makes
                        the pair fall back to the standard transport. The standard transport
                        is the default: LowLatency gains little at the median and stalls now
                        and then in the tail (docs/experiments.md, Link latency)
    shm=1               allow Zenoh shared memory (default off: our frames are far below its size
                        threshold, and it adds a segment per process for nothing)
    ==================  ===========================================================================

    At least one endpoint is required unless multicast scouting is on: an isolated session would
    silently receive nothing. Several stations and vehicles share one router
    (``rgblimp zenoh-router --listen tcp/0.0.0.0:7447``) and use ``mode=client`` with their own
    ``key=rgblimp/<id>``; a dashboard on another machine connects the same way with
    ``role=monitor``. Example pair on one machine:
    station ``zenoh://?key=rgblimp/1&listen=tcp/127.0.0.1:7447``, device
    ``zenoh://tcp/127.0.0.1:7447?key=rgblimp/1&role=device``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from urllib.parse import parse_qs

from comms.errors import LinkUriError

ROLE_KEYS = {
    "station": ("cmd", "telemetry"),
    "device": ("telemetry", "cmd"),
    "monitor": ("", "telemetry"),
}
ZENOH_MODES = ("peer", "client", "router")
_ZENOH_PARAMS = {
    "key",
    "role",
    "tx",
    "rx",
    "mode",
    "listen",
    "connect",
    "connect_timeout_ms",
    "retry",
    "multicast",
    "express",
    "ring",
    "congestion",
    "lowlatency",
    "shm",
}
# A Zenoh key chunk: no empty chunks and none of the characters Zenoh reserves.
_KEY_CHUNK = re.compile(r"^[^/*$#?]+$")
_ENDPOINT = re.compile(r"^[a-z][a-z0-9-]*/\S+$")


@dataclass(frozen=True)
class UdpSpec:
    """A parsed ``udp://`` URI: where to bind and, optionally, the fixed peer."""

    uri: str
    host: str
    port: int
    peer: tuple[str, int] | None
    receiver: str | None = None  # "thread" | "caller"; None: as the program opening it says


@dataclass(frozen=True)
class ZenohSpec:
    """A parsed ``zenoh://`` URI: the session configuration and the two key expressions."""

    uri: str
    mode: str
    listen: tuple[str, ...]
    connect: tuple[str, ...]
    tx_key: str | None
    rx_key: str | None
    multicast: bool
    connect_timeout_ms: int
    retry: bool
    express: bool
    ring_capacity: int
    congestion: str = "drop"
    lowlatency: bool = False
    shared_memory: bool = False


def parse_uri(uri: str) -> UdpSpec | ZenohSpec:
    """Parse a link URI; raise `LinkUriError` naming the URI and the offending part."""
    if not isinstance(uri, str) or "://" not in uri:
        raise LinkUriError(f"link URI {uri!r}: expected 'udp://HOST:PORT' or 'zenoh://...'")
    scheme, rest = uri.split("://", 1)
    if scheme == "udp":
        return _parse_udp(uri, rest)
    if scheme == "zenoh":
        return _parse_zenoh(uri, rest)
    raise LinkUriError(f"link URI {uri!r}: unknown scheme {scheme!r}; expected 'udp' or 'zenoh'")


def parse_host_port(uri: str, text: str, what: str) -> tuple[str, int]:
    """Split ``HOST:PORT`` or ``[V6]:PORT``; `what` names the part in the error message."""
    if text.startswith("["):
        host, sep, port_text = text[1:].partition("]:")
    else:
        host, sep, port_text = text.rpartition(":")
    if not sep or not host:
        raise LinkUriError(f"link URI {uri!r}: {what} {text!r} is not HOST:PORT")
    if not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        raise LinkUriError(f"link URI {uri!r}: {what} port {port_text!r} is not 0..65535")
    return host, int(port_text)


def _query(uri: str, text: str, allowed: set[str]) -> dict[str, list[str]]:
    try:
        params = parse_qs(text, keep_blank_values=True, strict_parsing=bool(text))
    except ValueError as exc:
        raise LinkUriError(f"link URI {uri!r}: malformed query {text!r}") from exc
    unknown = sorted(set(params) - allowed)
    if unknown:
        raise LinkUriError(
            f"link URI {uri!r}: unknown option(s) {', '.join(unknown)}; "
            f"expected {', '.join(sorted(allowed))}"
        )
    return params


def _single(uri: str, params: dict[str, list[str]], name: str, default: str) -> str:
    values = params.get(name, [default])
    if len(values) != 1:
        raise LinkUriError(f"link URI {uri!r}: option {name!r} given {len(values)} times")
    return values[0]


def _flag(uri: str, params: dict[str, list[str]], name: str, default: bool) -> bool:
    value = _single(uri, params, name, "1" if default else "0")
    if value not in ("0", "1", "true", "false"):
        raise LinkUriError(f"link URI {uri!r}: option {name}={value!r}; expected 0 or 1")
    return value in ("1", "true")


def _positive_int(uri: str, params: dict[str, list[str]], name: str, default: int) -> int:
    value = _single(uri, params, name, str(default))
    if not value.isdigit() or int(value) <= 0:
        raise LinkUriError(
            f"link URI {uri!r}: option {name}={value!r}; expected a positive integer"
        )
    return int(value)


def _parse_udp(uri: str, rest: str) -> UdpSpec:
    address, _, query = rest.partition("?")
    host, port = parse_host_port(uri, address, "bind address")
    params = _query(uri, query, {"peer", "receiver"})
    peer_text = _single(uri, params, "peer", "")
    peer = parse_host_port(uri, peer_text, "peer") if peer_text else None
    if peer is not None and peer[1] == 0:
        raise LinkUriError(f"link URI {uri!r}: peer port must not be 0")
    receiver = _single(uri, params, "receiver", "") or None
    if receiver not in (None, "thread", "caller"):
        raise LinkUriError(f"link URI {uri!r}: receiver={receiver!r}; expected thread or caller")
    return UdpSpec(uri=uri, host=host, port=port, peer=peer, receiver=receiver)


def _endpoints(uri: str, params: dict[str, list[str]], name: str) -> list[str]:
    found = [ep for value in params.get(name, []) for ep in value.split(",") if ep]
    for endpoint in found:
        if not _ENDPOINT.match(endpoint):
            raise LinkUriError(
                f"link URI {uri!r}: {name} endpoint {endpoint!r} is not PROTO/ADDRESS "
                "(e.g. tcp/127.0.0.1:7447)"
            )
    return found


def _key(uri: str, base: str, suffix: str, receive_only: bool) -> str | None:
    if not suffix:
        return None
    key = f"{base}/{suffix}"
    for chunk in key.split("/"):
        if chunk == "*" and receive_only:
            continue
        if not _KEY_CHUNK.match(chunk):
            raise LinkUriError(
                f"link URI {uri!r}: key expression {key!r} has an empty or reserved chunk "
                f"{chunk!r} ('*' is allowed only on the receive side)"
            )
    return key


def _parse_zenoh(uri: str, rest: str) -> ZenohSpec:
    locator, _, query = rest.partition("?")
    locator = locator.strip("/")
    params = _query(uri, query, _ZENOH_PARAMS)
    base = _single(uri, params, "key", "")
    if not base:
        raise LinkUriError(f"link URI {uri!r}: missing key=BASE (e.g. key=rgblimp/1)")
    role = _single(uri, params, "role", "station")
    if role not in ROLE_KEYS:
        raise LinkUriError(f"link URI {uri!r}: role={role!r}; expected station, device or monitor")
    mode = _single(uri, params, "mode", "peer")
    if mode not in ZENOH_MODES:
        raise LinkUriError(f"link URI {uri!r}: mode={mode!r}; expected peer, client or router")
    default_tx, default_rx = ROLE_KEYS[role]
    tx_key = _key(uri, base, _single(uri, params, "tx", default_tx), receive_only=False)
    rx_key = _key(uri, base, _single(uri, params, "rx", default_rx), receive_only=True)
    if tx_key is None and rx_key is None:
        raise LinkUriError(f"link URI {uri!r}: neither tx nor rx key; the link would do nothing")
    connect = ([locator] if locator else []) + _endpoints(uri, params, "connect")
    if locator and not _ENDPOINT.match(locator):
        raise LinkUriError(
            f"link URI {uri!r}: endpoint {locator!r} is not PROTO/ADDRESS (e.g. tcp/127.0.0.1:7447)"
        )
    listen = _endpoints(uri, params, "listen")
    multicast = _flag(uri, params, "multicast", False)
    if not (connect or listen or multicast):
        raise LinkUriError(
            f"link URI {uri!r}: no endpoint; give zenoh://PROTO/ADDRESS, connect= or listen= "
            "(multicast scouting is off by default)"
        )
    if mode == "client" and not connect and not multicast:
        raise LinkUriError(f"link URI {uri!r}: mode=client needs an endpoint to connect to")
    congestion = _single(uri, params, "congestion", "drop")
    if congestion not in ("drop", "block"):
        raise LinkUriError(f"link URI {uri!r}: congestion={congestion!r}; expected drop or block")
    return ZenohSpec(
        uri=uri,
        mode=mode,
        listen=tuple(listen),
        connect=tuple(connect),
        tx_key=tx_key,
        rx_key=rx_key,
        multicast=multicast,
        connect_timeout_ms=_positive_int(uri, params, "connect_timeout_ms", 2000),
        retry=_flag(uri, params, "retry", False),
        express=_flag(uri, params, "express", True),
        ring_capacity=_positive_int(uri, params, "ring", 256),
        congestion=congestion,
        lowlatency=_flag(uri, params, "lowlatency", False),
        shared_memory=_flag(uri, params, "shm", False),
    )
