"""OptiTrack NatNet: the bytes of Motive's frame-of-data stream and of the connect exchange.

Stdlib only and no sockets (station/mocap/natnet_source.py owns those). Written from the layout the
NatNet SDK documents and its PythonClient (NatNetClient.py) reads; tested against packets built
from that layout (tests/natnet_packets.py), NOT against a live Motive.

Every NatNet message, little-endian:

    message_id u16 | payload_size u16 | payload (payload_size bytes, the rest of the datagram)

Ids used here: 0 NAT_CONNECT, 1 NAT_SERVERINFO, 7 NAT_FRAMEOFDATA, 10 NAT_KEEPALIVE.

NAT_SERVERINFO payload: application name (256 bytes, NUL padded) | server version 4 × u8 |
NatNet stream version 4 × u8 (major, minor, build, revision) | (NatNet 3+: clock frequency u64,
data port u16, multicast u8, multicast group 4 bytes; not needed here and not required).

NAT_FRAMEOFDATA payload, NatNet 3.0 to 4.x ("[bc]" = an i32 byte count of the section's items
that follows the count from NatNet 4.1 on; it lets a reader skip a section it does not want):

    frame_number i32
    marker sets       count i32 [bc] × (name NUL-terminated, n i32, n × 3 f32)
    unlabeled markers count i32 [bc] × 3 f32
    rigid bodies      count i32 [bc] × RIGID BODY (38 bytes)
    skeletons         count i32 [bc] × (id i32, n i32, n × RIGID BODY)
    assets (4.1+)     count i32  bc  × (skipped by its byte count)
    labeled markers   count i32 [bc] × (id i32, 3 f32, size f32, params i16, residual f32)
    force plates      count i32 [bc] × (id i32, channels i32, channels × (n i32, n × f32))
    devices           count i32 [bc] × (same shape as force plates)
    suffix            timecode u32, timecode_sub u32, timestamp f64 (s, Motive's clock),
                      mid-exposure, data-received, transmit stamps 3 × u64 (clock ticks),
                      (4.1+: precision timestamp secs u32, fractional u32), params i16,
                      then optionally the SDK's end-of-data tag i32 (0)

    RIGID BODY = id i32 | position 3 × f32 (m, Motive's world axes) | qx qy qz qw 4 × f32 |
                 mean marker error f32 (m) | params i16 (bit 0: tracking valid)

Every count and length is checked against the bytes that remain before it is used; anything
that does not fit raises `NatNetError` (a ValueError), and nothing else escapes the parser.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

NAT_CONNECT = 0
NAT_SERVERINFO = 1
NAT_FRAMEOFDATA = 7
NAT_KEEPALIVE = 10

SUPPORTED_MAJOR = (3, 4)
"""NatNet stream versions this parser reads: 3.0, 3.1, 4.0, 4.1 and later 4.x."""

_HEADER = struct.Struct("<HH")
_I32 = struct.Struct("<i")
_RIGID_BODY = struct.Struct("<i3f4ffh")
_LABELED_MARKER_SIZE = 4 + 12 + 4 + 2 + 4
_SUFFIX_3 = struct.Struct("<IIdQQQ")
_PRECISION_TIME = struct.Struct("<II")
_PARAMS = struct.Struct("<h")
_SERVER_NAME_SIZE = 256
RIGID_BODY_SIZE = _RIGID_BODY.size
TRACKING_VALID = 0x01


class NatNetError(ValueError):
    """A datagram that is not a well-formed NatNet message (the message says what and where)."""


@dataclass(frozen=True)
class RigidBody:
    """One rigid body of a frame, as Motive reports it (Motive's axes, metres)."""

    body_id: int
    position_m: tuple[float, float, float]
    quaternion_xyzw: tuple[float, float, float, float]
    mean_error_m: float
    tracking_valid: bool


@dataclass(frozen=True)
class Frame:
    """The parts of a NAT_FRAMEOFDATA the station uses."""

    frame_number: int
    rigid_bodies: tuple[RigidBody, ...]
    timestamp_s: float
    """Motive's timestamp of the frame (seconds since its clock started)."""

    def body(self, body_id: int) -> RigidBody | None:
        return next((b for b in self.rigid_bodies if b.body_id == body_id), None)


@dataclass(frozen=True)
class ServerInfo:
    application: str
    server_version: tuple[int, int, int, int]
    natnet_version: tuple[int, int, int, int]


class _Reader:
    """Bounds-checked little-endian reads over one payload."""

    def __init__(self, data: bytes | memoryview, what: str) -> None:
        self.data = memoryview(data)
        self.offset = 0
        self.what = what

    @property
    def remaining(self) -> int:
        return len(self.data) - self.offset

    def take(self, size: int, field: str) -> memoryview:
        if size < 0 or size > self.remaining:
            raise NatNetError(
                f"{self.what}: {field} needs {size} bytes at offset {self.offset},"
                f" {self.remaining} left"
            )
        chunk = self.data[self.offset : self.offset + size]
        self.offset += size
        return chunk

    def unpack(self, layout: struct.Struct, field: str) -> tuple:
        return layout.unpack(self.take(layout.size, field))

    def count(self, field: str, item_size: int) -> int:
        """A non-negative i32 count whose items (at least `item_size` bytes each) still fit."""
        (n,) = self.unpack(_I32, f"{field} count")
        if n < 0 or n * item_size > self.remaining:
            raise NatNetError(
                f"{self.what}: {field} count {n} at offset {self.offset - 4} does not fit"
                f" in the {self.remaining} bytes left"
            )
        return n

    def cstring(self, field: str) -> bytes:
        end = bytes(self.data[self.offset :]).find(b"\0")
        if end < 0:
            raise NatNetError(f"{self.what}: {field} at offset {self.offset} has no NUL")
        text = bytes(self.take(end + 1, field)[:end])
        return text


def split_message(data: bytes | memoryview) -> tuple[int, memoryview]:
    """(message_id, payload) of one datagram; NatNetError when the sizes disagree."""
    if len(data) < _HEADER.size:
        raise NatNetError(f"NatNet datagram of {len(data)} bytes, shorter than its header")
    message_id, size = _HEADER.unpack_from(data)
    if size != len(data) - _HEADER.size:
        raise NatNetError(
            f"NatNet message {message_id} says {size} payload bytes, the datagram has"
            f" {len(data) - _HEADER.size}"
        )
    return message_id, memoryview(data)[_HEADER.size :]


def _has_byte_counts(version: tuple[int, int]) -> bool:
    return version >= (4, 1)


def check_version(version: tuple[int, int]) -> None:
    if version[0] not in SUPPORTED_MAJOR:
        raise NatNetError(
            f"NatNet stream version {version[0]}.{version[1]} is not supported (3.0 to 4.x)"
        )


def _rigid_bodies(r: _Reader, n: int, field: str) -> list[RigidBody]:
    bodies = []
    for _ in range(n):
        body_id, px, py, pz, qx, qy, qz, qw, error, params = r.unpack(_RIGID_BODY, field)
        bodies.append(
            RigidBody(
                body_id=body_id,
                position_m=(px, py, pz),
                quaternion_xyzw=(qx, qy, qz, qw),
                mean_error_m=error,
                tracking_valid=bool(params & TRACKING_VALID),
            )
        )
    return bodies


def _section(r: _Reader, field: str, item_size: int, counted: bool) -> tuple[int, _Reader]:
    """(count, reader over the items): a sub-reader bounded by the byte count from 4.1 on."""
    n = r.count(field, item_size)
    if not counted:
        return n, r
    (size,) = r.unpack(_I32, f"{field} byte count")
    body = _Reader(r.take(size, f"{field} items"), f"{r.what} {field}")
    return n, body


def _end_section(body: _Reader, outer: _Reader, field: str) -> None:
    if body is not outer and body.remaining:
        raise NatNetError(f"{outer.what}: {field} byte count leaves {body.remaining} unread")


def _skip_channels(r: _Reader, n: int, field: str) -> None:
    for _ in range(n):
        r.take(4, f"{field} id")
        for _ in range(r.count(f"{field} channel", 4)):
            r.take(4 * r.count(f"{field} frame", 4), f"{field} values")


def parse_frame(payload: bytes | memoryview, version: tuple[int, int]) -> Frame:
    """The frame number, rigid bodies and timestamp of a NAT_FRAMEOFDATA payload."""
    check_version(version)
    counted = _has_byte_counts(version)
    r = _Reader(payload, f"NatNet {version[0]}.{version[1]} frame")
    (frame_number,) = r.unpack(_I32, "frame number")
    r.what = f"{r.what} {frame_number}"

    n, s = _section(r, "marker sets", 5, counted)
    for _ in range(n):
        s.cstring("marker set name")
        s.take(12 * s.count("marker set markers", 12), "marker set markers")
    _end_section(s, r, "marker sets")

    n, s = _section(r, "unlabeled markers", 12, counted)
    s.take(12 * n, "unlabeled markers")
    _end_section(s, r, "unlabeled markers")

    n, s = _section(r, "rigid bodies", RIGID_BODY_SIZE, counted)
    bodies = _rigid_bodies(s, n, "rigid body")
    _end_section(s, r, "rigid bodies")

    n, s = _section(r, "skeletons", 8, counted)
    for _ in range(n):
        s.take(4, "skeleton id")
        _rigid_bodies(s, s.count("skeleton bones", RIGID_BODY_SIZE), "skeleton bone")
    _end_section(s, r, "skeletons")

    if counted:  # assets exist from 4.1 on and always carry a byte count: skipped whole
        _section(r, "assets", 0, counted)

    n, s = _section(r, "labeled markers", _LABELED_MARKER_SIZE, counted)
    s.take(_LABELED_MARKER_SIZE * n, "labeled markers")
    _end_section(s, r, "labeled markers")

    for field in ("force plates", "devices"):
        n, s = _section(r, field, 8, counted)
        _skip_channels(s, n, field)
        _end_section(s, r, field)

    _timecode, _sub, timestamp_s, _mid, _received, _transmit = r.unpack(_SUFFIX_3, "suffix")
    if counted:
        r.unpack(_PRECISION_TIME, "precision timestamp")
    r.unpack(_PARAMS, "frame params")
    if r.remaining not in (0, _I32.size):
        raise NatNetError(f"{r.what}: {r.remaining} bytes after the frame suffix")
    return Frame(frame_number=frame_number, rigid_bodies=tuple(bodies), timestamp_s=timestamp_s)


def parse_server_info(payload: bytes | memoryview) -> ServerInfo:
    """Application name and versions of a NAT_SERVERINFO payload."""
    r = _Reader(payload, "NatNet server info")
    name = bytes(r.take(_SERVER_NAME_SIZE, "application name")).split(b"\0", 1)[0]
    return ServerInfo(
        application=name.decode("utf-8", errors="replace"),
        server_version=_version(r, "server version"),
        natnet_version=_version(r, "NatNet version"),
    )


def _version(r: _Reader, field: str) -> tuple[int, int, int, int]:
    major, minor, build, revision = r.take(4, field)
    return (major, minor, build, revision)


def message(message_id: int, payload: bytes = b"") -> bytes:
    """One NatNet message (header and payload)."""
    if len(payload) > 0xFFFF:
        raise NatNetError(f"NatNet payload of {len(payload)} bytes does not fit its u16 size")
    return _HEADER.pack(message_id, len(payload)) + payload


def connect_request() -> bytes:
    """NAT_CONNECT as the SDK sends it: "Ping", NUL padded to the name field, no version ask."""
    return message(NAT_CONNECT, b"Ping".ljust(_SERVER_NAME_SIZE, b"\0") + bytes(4 + 4))


def keepalive_request() -> bytes:
    return message(NAT_KEEPALIVE)
