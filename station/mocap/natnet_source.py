"""An OptiTrack Motive (NatNet) mocap source: `MocapSample`s of one rigid body (a MocapSource).

    natnet://SERVER_IP[:COMMAND_PORT]?rigid_body=ID[&mode=multicast|unicast]
        [&multicast=239.255.42.99][&data_port=1511][&local=IP][&version=4.1]
        [&up=y|z][&forward=x|-x|y|-y|z|-z][&rate_hz=120][&timeout=2]

- rigid_body: the Streaming ID of the vehicle's rigid body in Motive (required).
- mode: Motive's "Transmission Type". multicast (default): frames arrive on `data_port` from the
  group `multicast`, joined on interface `local`. unicast: the station sends NAT_CONNECT from one
  socket on `local` and Motive streams to that socket's address; a NAT_KEEPALIVE goes out every
  second so Motive keeps streaming.
- version: the NatNet stream version (3.0, 3.1, 4.0, 4.1, ...). Without it the station asks the
  server on its command port (COMMAND_PORT, default 1510: NAT_CONNECT, answered by
  NAT_SERVERINFO) and refuses to start, saying so, when no answer comes within `timeout` s. Give
  it when the command port is not reachable (a multicast listener then sends nothing at all).
- up, forward: Motive's up axis (y, Motive's default, or z) and the Motive axis that points along
  the arena's +x (the station's forward, NED north), default x. The station's z-up world is
  x = forward, z = up, y = z × x (left), so position and quaternion are rotated by one fixed
  matrix M (the adapter's `axes_to_zup`, station/mocap/adapter.py): p_zup = M·p_motive and,
  because Motive's rigid-body axes coincide with its world axes
  at the pose the body was created in, R_zup = M·R_motive·Mᵀ, i.e. q_zup = (M·q_xyz, q_w). Create
  (or reset the orientation of) the rigid body with the vehicle level and its nose along the
  arena's +x, so that the body axes become FLU. `MocapInput` then makes NED of it as for every
  source. Units: Motive streams metres (leave its streaming unit at metres).
- rate_hz: Motive's frame rate (default 120, its usual camera rate); the station's readiness
  band for the mocap rate is half to twice it (the emulator's stream is 60 Hz, so a 120 Hz
  Motive would sit on the edge of that band and a 240 Hz one outside it).

Samples carry Motive's frame number and its frame timestamp as `capture_time_s` and the station's
clock on reception. A frame in which the body is absent or "tracking valid" is off counts as
`untracked` (a dropout, as on the emulator's wire); a datagram the parser rejects
(station/mocap/natnet.py, `NatNetError`) or a non-finite pose counts as `malformed`; neither stops
the station.

Threads: none of its own. `read`/`poll`/`pump`/`close` run on the caller's thread and read the
sockets without blocking beyond the `timeout` asked for; the kernel buffers frames between polls.
"""

from __future__ import annotations

import contextlib
import math
import select
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass
from urllib.parse import parse_qsl, urlsplit

import numpy as np

from station.common.errors import UserError
from station.mocap import natnet
from station.mocap.adapter import MocapSample, axes_to_zup, zup_pose
from station.mocap.base import PollingSource

SCHEME = "natnet"
COMMAND_PORT = 1510
DATA_PORT = 1511
MULTICAST_GROUP = "239.255.42.99"
KEEPALIVE_PERIOD_S = 1.0
_RECV_BUFFER_BYTES = 1 << 20
_MAX_DATAGRAM = 65535
_OPTIONS = {"rigid_body", "mode", "multicast", "data_port", "local", "version", "up", "forward"}
_OPTIONS |= {"timeout", "rate_hz"}


def motive_to_zup(up: str = "y", forward: str = "x") -> np.ndarray:
    """M, the rotation taking Motive's world axes to the station's z-up (the adapter's
    `axes_to_zup`, with Motive's default up axis, y)."""
    return axes_to_zup(up, forward)


@dataclass(frozen=True)
class NatNetOptions:
    server: str
    command_port: int
    rigid_body: int
    unicast: bool
    multicast_group: str
    data_port: int
    local: str
    version: tuple[int, int] | None
    up: str
    forward: str
    timeout_s: float
    rate_hz: float


def _int(uri: str, key: str, text: str, low: int, high: int) -> int:
    try:
        value = int(text)
    except ValueError:
        value = low - 1
    if not low <= value <= high:
        raise UserError(f"--mocap {uri}: {key}={text!r}, expected an integer {low}..{high}")
    return value


def parse_natnet_uri(uri: str) -> NatNetOptions:
    """The options of a natnet:// URI; UserError naming the URI, key and what was expected."""
    parts = urlsplit(uri)
    if parts.scheme != SCHEME or not parts.hostname:
        raise UserError(f"--mocap {uri}: expected natnet://SERVER_IP?rigid_body=ID")
    query = dict(parse_qsl(parts.query, keep_blank_values=True, strict_parsing=False))
    unknown = set(query) - _OPTIONS
    if unknown:
        raise UserError(
            f"--mocap {uri}: unknown option {sorted(unknown)}; known {sorted(_OPTIONS)}"
        )
    if "rigid_body" not in query:
        raise UserError(f"--mocap {uri}: rigid_body=ID (Motive's Streaming ID) is required")
    mode = query.get("mode", "multicast")
    if mode not in ("multicast", "unicast"):
        raise UserError(f"--mocap {uri}: mode={mode!r}, expected multicast or unicast")
    version = None
    if "version" in query:
        text = query["version"]
        try:
            major, minor = (int(v) for v in text.split(".")[:2])
            natnet.check_version((major, minor))
        except (ValueError, natnet.NatNetError):
            raise UserError(f"--mocap {uri}: version={text!r}, expected 3.0 to 4.x") from None
        version = (major, minor)
    try:
        motive_to_zup(query.get("up", "y"), query.get("forward", "x"))
        timeout_s = float(query.get("timeout", "2"))
        rate_hz = float(query.get("rate_hz", "120"))
        port = parts.port
    except ValueError as exc:
        raise UserError(f"--mocap {uri}: {exc}") from None
    if not 1 <= rate_hz <= 1000:
        raise UserError(f"--mocap {uri}: rate_hz={rate_hz}, expected Motive's frame rate 1..1000")
    if not 0 < timeout_s <= 60:
        raise UserError(f"--mocap {uri}: timeout={timeout_s}, expected 0 < s <= 60")
    for host_key in ("multicast", "local"):
        if host_key in query:
            try:
                socket.inet_aton(query[host_key])
            except OSError:
                raise UserError(
                    f"--mocap {uri}: {host_key}={query[host_key]!r}, expected an IPv4 address"
                ) from None
    return NatNetOptions(
        server=parts.hostname,
        command_port=COMMAND_PORT if port is None else port,
        rigid_body=_int(uri, "rigid_body", query["rigid_body"], 0, 2**31 - 1),
        unicast=mode == "unicast",
        multicast_group=query.get("multicast", MULTICAST_GROUP),
        data_port=_int(uri, "data_port", query.get("data_port", str(DATA_PORT)), 1, 65535),
        local=query.get("local", "0.0.0.0"),
        version=version,
        up=query.get("up", "y"),
        forward=query.get("forward", "x"),
        timeout_s=timeout_s,
        rate_hz=rate_hz,
    )


class NatNetStream(PollingSource):
    """Samples of one rigid body from Motive's frame stream (a `MocapSource`)."""

    def __init__(
        self,
        uri: str,
        *,
        clock: Callable[[], float] = time.monotonic,
        queue_size: int = 256,
    ) -> None:
        self.options = parse_natnet_uri(uri)
        self.uri = uri
        self._clock = clock
        self.malformed = 0
        """Datagrams the NatNet parser rejected, and frames with a non-finite pose of our body."""
        self.untracked = 0
        """Frames in which our body was absent or Motive had lost it (tracking valid off)."""
        self.server_info: natnet.ServerInfo | None = None
        self._m = motive_to_zup(self.options.up, self.options.forward)
        self._server = (self.options.server, self.options.command_port)
        self._sockets: list[socket.socket] = []
        self._last_keepalive_s = -math.inf
        self._version = self.options.version
        del queue_size  # the kernel's receive buffer is the queue (see _RECV_BUFFER_BYTES)
        try:
            self._open()
        except BaseException:
            self.close()
            raise

    @property
    def nominal_rate_hz(self) -> float:
        """The rate Motive is set to stream at (the URI's rate_hz)."""
        return self.options.rate_hz

    @property
    def version(self) -> tuple[int, int]:
        """The NatNet version frames are parsed as: the URI's, else what Motive announced."""
        if self._version is None:  # the constructor raises rather than leave it unknown
            raise RuntimeError(f"{self.uri}: the NatNet version is not known yet")
        return self._version

    def _socket(self, port: int) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
        self._sockets.append(sock)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _RECV_BUFFER_BYTES)
        local = self.options.local if port == 0 or self.options.unicast else ""
        sock.bind((local, port))
        return sock

    def _open(self) -> None:
        o = self.options
        try:
            self._command = self._socket(0)
            if not o.unicast:
                data = self._socket(o.data_port)
                membership = socket.inet_aton(o.multicast_group) + socket.inet_aton(o.local)
                data.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, membership)
            if o.unicast or o.version is None:
                self._command.sendto(natnet.connect_request(), self._server)
                self._last_keepalive_s = self._clock()
        except OSError as exc:
            raise UserError(f"--mocap {self.uri}: cannot open the NatNet sockets: {exc}") from None
        if o.version is None:
            self._await_server_info()

    def _await_server_info(self) -> None:
        deadline = self._clock() + self.options.timeout_s
        while (remaining := deadline - self._clock()) > 0:
            if not select.select([self._command], [], [], remaining)[0]:
                break
            try:
                message_id, payload = natnet.split_message(self._command.recv(_MAX_DATAGRAM))
                if message_id != natnet.NAT_SERVERINFO:
                    continue
                info = natnet.parse_server_info(payload)
            except natnet.NatNetError:
                self.malformed += 1
                continue
            except OSError:
                continue  # e.g. ICMP port unreachable reported on the socket: keep waiting
            version = info.natnet_version[:2]
            try:
                natnet.check_version(version)
            except natnet.NatNetError as exc:
                raise UserError(f"--mocap {self.uri}: {info.application} streams {exc}") from None
            self.server_info, self._version = info, version
            return
        raise UserError(
            f"--mocap {self.uri}: no NAT_SERVERINFO from {self._server[0]}:{self._server[1]}"
            f" within {self.options.timeout_s} s (is Motive streaming, is the command port"
            " reachable?); give version=X.Y to listen without the command channel"
        )

    def _keepalive(self) -> None:
        if self.options.unicast and self._clock() - self._last_keepalive_s >= KEEPALIVE_PERIOD_S:
            self._last_keepalive_s = self._clock()
            # An unreachable server is not an error here: the mocap-rate readiness check shows it.
            with contextlib.suppress(OSError):
                self._command.sendto(natnet.keepalive_request(), self._server)

    def _sample(self, data: bytes) -> MocapSample | None:
        """The sample of our body in one datagram, or None (counted) when there is none."""
        try:
            message_id, payload = natnet.split_message(data)
            if message_id != natnet.NAT_FRAMEOFDATA:
                return None
            frame = natnet.parse_frame(payload, self.version)
        except natnet.NatNetError:
            self.malformed += 1
            return None
        body = frame.body(self.options.rigid_body)
        if body is None or not body.tracking_valid:
            self.untracked += 1
            return None
        values = (*body.position_m, *body.quaternion_xyzw, frame.timestamp_s)
        if not all(math.isfinite(v) for v in values) or not any(body.quaternion_xyzw):
            self.malformed += 1
            return None
        position, quaternion = zup_pose(self._m, body.position_m, body.quaternion_xyzw)
        return MocapSample(
            frame_number=frame.frame_number,
            capture_time_s=frame.timestamp_s,
            receive_time_s=self._clock(),
            position_zup_m=position,
            quaternion_xyzw=quaternion,
        )

    def read(self, timeout: float | None = 0.0) -> MocapSample | None:
        """The next sample of our body, waiting up to `timeout` s; None when none came."""
        deadline = None if timeout is None else self._clock() + timeout
        while True:
            self._keepalive()
            remaining = None if deadline is None else max(0.0, deadline - self._clock())
            if remaining is None:
                remaining = KEEPALIVE_PERIOD_S  # wake up to keep a unicast stream alive
            ready = select.select(self._sockets, [], [], remaining)[0]
            if not ready:
                if deadline is None:
                    continue
                return None
            for sock in ready:
                try:
                    data = sock.recv(_MAX_DATAGRAM)
                except OSError:
                    continue
                sample = self._sample(data)
                if sample is not None:
                    return sample

    def close(self) -> None:
        for sock in self._sockets:
            sock.close()
        self._sockets.clear()
