"""The one codec: frames messages with header, CRC and tag, and checks all of it on the way in.

Frame layout and the CRC are described in `schema.py`. Decoding checks, in this order: size
(TOO_SHORT / TOO_LONG), magic, version, flags, total length against payload_len, CRC (seeded with
the schema hash), known message id, payload size for that id, signature (UNSIGNED when a key is
configured and the frame is not signed, BAD_TAG when the tag is wrong or cannot be checked),
payload values (enum members, finite floats), then (Codec.decode only) the sender: a frame
carrying the decoder's own sender id is REFLECTED (our own frame echoed back, e.g. by a
misconfigured relay or an attacker replaying what we sent: it is authentic, so only the id tells),
a sender not yet known while `max_peers` senders are tracked is TOO_MANY_SENDERS (forgetting one
instead would make its recorded frames fresh again), then freshness: per sender, the sequence
must be newer than the last accepted one (serial-number arithmetic on 32 bits, so the counter may
wrap: a frame is newer when it is 1..2**31-1 ahead) and the timestamp must not go backwards.

Signing (`session.py`): with a key, Hello and Identity are signed with the vehicle key, every
other frame with the session key of one device boot (`Codec(boot_id=...)` or `Codec.bind`): a
station binds when it accepts an Identity answering its Hello, a device at boot. Until then a
keyed codec encodes nothing but Hello and Identity and refuses every other frame as BAD_TAG.

`decode` raises only `DecodeError` subclasses; each has `.reason` (a `Reject`) and a message a
person can read. `ReplayError.frame` is the authenticated frame that was only too old, so a
station can accept an Identity answering its own Hello nonce from a rebooted device
(`accept_reboot(error, nonce)`, or `reset_peer(sender_id)` and decode again).

Threads: `encode` may be called from any thread; `decode` and `reset_peer` too (the sequence
counter is an itertools.count, advanced atomically; one lock guards the replay state; nothing
else is shared).
"""

from __future__ import annotations

import hmac
import itertools
import struct
import threading
import zlib
from dataclasses import dataclass
from typing import Any

from firmware_protocol import native
from firmware_protocol.fastpath import Signer as _Signer
from firmware_protocol.fastpath import build_tables, native_layouts
from firmware_protocol.keys import generate_key, load_key, write_key
from firmware_protocol.messages import MESSAGES, Identity, Reject, spec_of
from firmware_protocol.schema import (
    CRC_BYTES,
    CRC_SEED,
    FLAG_SIGNED,
    HEADER,
    HEADER_BYTES,
    KNOWN_FLAGS,
    MAGIC,
    MAX_FRAME_BYTES,
    MAX_PAYLOAD_BYTES,
    MIN_FRAME_BYTES,
    PROTOCOL_VERSION,
    TAG_BYTES,
)
from firmware_protocol.session import SESSION_FREE, session_key
from firmware_protocol.wire import fast_constructor

__all__ = [
    "DEVICE_MAX_PEERS",
    "MAX_FRAME_BYTES",
    "Codec",
    "DecodeError",
    "EncodeError",
    "Frame",
    "Header",
    "Reject",
    "ReplayError",
    "SenderError",
    "decode_frame",
    "encode_frame",
    "generate_key",
    "load_key",
    "station_first_sequence",
    "write_key",
]

_CRC = struct.Struct("<I")
# Senders whose replay state a device keeps (the C codec's default RGB_MAX_PEERS): an emulated
# device passes it as Codec(max_peers=...) so it refuses what the firmware refuses.
DEVICE_MAX_PEERS = 4
_SEQ_MOD = 1 << 32
_SEQ_HALF = 1 << 31
_SESSION_FREE_IDS = frozenset(s.msg_id for s in MESSAGES.values() if s.name in SESSION_FREE)
_SESSION_FREE_CLASSES = frozenset(s.cls for s in MESSAGES.values() if s.name in SESSION_FREE)


class _NoSession:
    """The signer of a bound frame on a keyed codec that has no session yet: nothing verifies."""


_NO_SESSION: Any = _NoSession()


@dataclass(frozen=True, slots=True)
class Header:
    version: int
    msg_id: int
    flags: int
    sender_id: int
    sequence: int
    timestamp_us: int
    payload_len: int

    @property
    def signed(self) -> bool:
        return bool(self.flags & FLAG_SIGNED)


@dataclass(frozen=True, slots=True)
class Frame:
    header: Header
    message: Any


_new_header = fast_constructor(Header)
_new_frame = fast_constructor(Frame)
# The common case in one generated function per message (see `fastpath`); each returns None for
# anything else, which then takes the checked path below. _FAST_DECODE_REPLAY's functions also
# do Codec.decode's replay check on the codec they are given (accepting only the usual frame).
_FAST_ENCODE, _FAST_DECODE, _FAST_DECODE_REPLAY = build_tables(Header, Frame)
# The same common case in C when it could be built (see `native`): one call per frame. It too
# returns None for anything else, and the Python paths then decide.
_NATIVE = native.load()
if _NATIVE is not None:
    _NATIVE.setup(*native_layouts(Header, Frame))


class DecodeError(Exception):
    """A frame was refused; `.reason` says why in one word, str(error) in a sentence."""

    reason: Reject

    def __init__(self, reason: Reject, message: str) -> None:
        super().__init__(message)
        self.reason = reason


class FramingError(DecodeError):
    """Not a well-formed frame of this protocol version (magic, version, flags, sizes)."""


class IntegrityError(DecodeError):
    """The CRC does not match: corrupted, or the peer was built from other message definitions."""


class UnknownMessageError(DecodeError):
    """A well-formed frame of a message id this side does not know."""


class AuthenticationError(DecodeError):
    """Unsigned while a key is required, or the tag does not verify."""


class PayloadError(DecodeError):
    """An authentic frame whose payload holds an invalid value (enum, non-finite float)."""


class SenderError(DecodeError):
    """An authentic frame from a sender this decoder will not take: itself (REFLECTED), or a new
    sender while its replay table is full (TOO_MANY_SENDERS)."""


class ReplayError(DecodeError):
    """An authentic frame that is not newer than the last accepted from its sender."""

    def __init__(self, message: str, frame: Frame) -> None:
        super().__init__(Reject.REPLAY, message)
        self.frame = frame


class EncodeError(ValueError):
    """A message or header value that cannot be put on the wire (names the field)."""


def encode_frame(
    message: Any,
    *,
    sender_id: int,
    sequence: int,
    timestamp_us: int,
    key: bytes | None = None,
    boot_id: int | None = None,
) -> bytes:
    """One frame carrying `message`; signed when `key` is given (a bound message with the
    session key of `boot_id`, see `session.py`). No state (see Codec)."""
    return _encode(message, sender_id, sequence, timestamp_us, _signer_of(key, boot_id, message))


def _signer_of(key: bytes | None, boot_id: int | None, message: Any) -> Any:
    if key is None:
        return None
    if type(message) in _SESSION_FREE_CLASSES:
        return _Signer(key)
    return _NO_SESSION if boot_id is None else _Signer(session_key(key, boot_id))


def _encode(
    message: Any, sender_id: int, sequence: int, timestamp_us: int, signer: _Signer | None
) -> bytes:
    fast = _FAST_ENCODE.get((type(message), signer is not None))
    if fast is not None and signer is not _NO_SESSION:
        frame = fast(message, sender_id, sequence, timestamp_us, signer)
        if frame is not None:
            return frame
    return _encode_any(message, sender_id, sequence, timestamp_us, signer)


def _encode_any(
    message: Any, sender_id: int, sequence: int, timestamp_us: int, signer: _Signer | None
) -> bytes:
    """The general path: any message, every value checked (`_encode` tries the fast one)."""
    spec = spec_of(message)
    if signer is _NO_SESSION:
        raise EncodeError(
            f"{spec.name} is signed with a device boot's session key, and there is no session "
            "yet: send Hello and accept the Identity answering it first"
        )
    flags = FLAG_SIGNED if signer is not None else 0
    body = _encode_checked(spec, message, flags, sender_id, sequence, timestamp_us)
    body += _CRC.pack(zlib.crc32(body, CRC_SEED))
    if signer is not None:
        body += signer.tag(body)
    return body


def _encode_checked(
    spec: Any, message: Any, flags: int, sender_id: int, sequence: int, timestamp_us: int
) -> bytes:
    """Header + payload, checking every value and naming the field that does not fit."""
    try:
        payload = spec.pack(message)
    except ValueError as exc:
        raise EncodeError(str(exc)) from None
    try:
        head = HEADER.pack(
            MAGIC, PROTOCOL_VERSION, flags, spec.msg_id, sender_id, len(payload), sequence,
            timestamp_us,
        )  # fmt: skip
    except struct.error as exc:
        raise EncodeError(
            f"{spec.name} header: sender_id 0..255, sequence 0..2**32-1 and timestamp_us "
            f"0..2**64-1 expected, got {sender_id}, {sequence}, {timestamp_us} ({exc})"
        ) from None
    return head + payload


def decode_frame(
    data: bytes | bytearray | memoryview, *, key: bytes | None = None, boot_id: int | None = None
) -> Frame:
    """Check and decode one frame without replay state (see Codec.decode for the full check);
    a bound message is verified with the session key of `boot_id`."""
    if key is None:
        return _decode(data, None)
    vehicle = _Signer(key)
    session = _NO_SESSION if boot_id is None else _Signer(session_key(key, boot_id))
    return _decode(data, _pick(data, vehicle, session))


def _pick(data: bytes | bytearray | memoryview, vehicle: Any, session: Any) -> Any:
    """The signer that must verify this frame: by its message id (byte 4)."""
    return vehicle if len(data) > 4 and data[4] in _SESSION_FREE_IDS else session


def _decode(data: bytes | bytearray | memoryview, signer: _Signer | None) -> Frame:
    if type(data) is not bytes:
        data = bytes(memoryview(data))  # memoryview: an int or str is a TypeError, not zeros
    # Keyed by magic, version, flags and message id; None for anything unusual.
    fast = _FAST_DECODE.get(data[:5])
    if fast is not None and signer is not _NO_SESSION:
        frame = fast(data, signer)
        if frame is not None:
            return frame
    return _decode_checked(data, signer)


def _authenticate_and_unpack(
    data: bytes, body: bytes, signer: _Signer | None, spec: Any, signed: bool, tag_end: int
) -> Frame:
    """The last checks of both paths: signature (`body` is the signed part), payload values."""
    if signer is _NO_SESSION:
        raise AuthenticationError(
            Reject.BAD_TAG,
            f"{spec.name} is signed with a device boot's session key, and this side has no "
            "session yet: only Hello and Identity are accepted until an Identity answers a Hello",
        )
    if signer is not None:
        if not signed:
            raise AuthenticationError(
                Reject.UNSIGNED, f"unsigned {spec.name} refused: this side requires signed frames"
            )
        if not hmac.compare_digest(signer.tag(body), data[tag_end:]):
            raise AuthenticationError(
                Reject.BAD_TAG, f"{spec.name} tag does not verify: wrong key or altered frame"
            )
    elif signed:
        raise AuthenticationError(
            Reject.BAD_TAG, f"signed {spec.name} cannot be verified: this side has no key"
        )
    try:
        message = spec.unpack(data, HEADER_BYTES)
    except ValueError as exc:
        raise PayloadError(Reject.BAD_PAYLOAD, f"invalid payload: {exc}") from None
    _, version, flags, msg_id, sender_id, payload_len, sequence, timestamp_us = HEADER.unpack_from(
        data
    )
    header = _new_header(version, msg_id, flags, sender_id, sequence, timestamp_us, payload_len)
    return _new_frame(header, message)


def _crc_error() -> IntegrityError:
    return IntegrityError(
        Reject.CRC_MISMATCH,
        "CRC mismatch: the frame is corrupted, or the peer uses other message definitions "
        f"(this side's schema seed is 0x{CRC_SEED:08x})",
    )


def _decode_checked(data: bytes, signer: _Signer | None) -> Frame:
    """Every check in the documented order (any frame; `_decode_fast` covers the usual ones)."""
    size = len(data)
    if size < MIN_FRAME_BYTES:
        raise FramingError(
            Reject.TOO_SHORT,
            f"frame of {size} bytes is shorter than the {MIN_FRAME_BYTES}-byte minimum",
        )
    if size > MAX_FRAME_BYTES:
        raise FramingError(
            Reject.TOO_LONG, f"frame of {size} bytes exceeds the {MAX_FRAME_BYTES}-byte maximum"
        )
    magic, version, flags, msg_id, sender_id, payload_len, sequence, timestamp_us = (
        HEADER.unpack_from(data)
    )
    if magic != MAGIC:
        raise FramingError(
            Reject.BAD_MAGIC,
            f"bad magic 0x{magic.hex()} (expected 0x{MAGIC.hex()}): not an RGBlimp frame",
        )
    if version != PROTOCOL_VERSION:
        raise FramingError(
            Reject.BAD_VERSION,
            f"protocol version {version} is not supported (this side speaks {PROTOCOL_VERSION})",
        )
    if flags & ~KNOWN_FLAGS:
        raise FramingError(Reject.BAD_FLAGS, f"unknown flag bits 0x{flags & ~KNOWN_FLAGS:02x} set")
    if payload_len > MAX_PAYLOAD_BYTES:
        raise FramingError(
            Reject.TOO_LONG,
            f"payload_len {payload_len} exceeds the {MAX_PAYLOAD_BYTES}-byte maximum",
        )
    signed = flags & FLAG_SIGNED
    expected = HEADER_BYTES + payload_len + CRC_BYTES + (TAG_BYTES if signed else 0)
    if size != expected:
        raise FramingError(
            Reject.LENGTH_MISMATCH,
            f"frame is {size} bytes but its header announces {expected} "
            f"(payload_len {payload_len}, {'signed' if signed else 'unsigned'})",
        )
    crc_end = HEADER_BYTES + payload_len
    (crc,) = _CRC.unpack_from(data, crc_end)
    if zlib.crc32(memoryview(data)[:crc_end], CRC_SEED) != crc:
        raise _crc_error()
    spec = MESSAGES.get(msg_id)
    if spec is None:
        raise UnknownMessageError(Reject.UNKNOWN_MESSAGE, f"unknown message id 0x{msg_id:02x}")
    if payload_len != spec.size:
        raise FramingError(
            Reject.LENGTH_MISMATCH,
            f"{spec.name} payload is {spec.size} bytes, frame carries {payload_len}",
        )
    tag_end = crc_end + CRC_BYTES
    return _authenticate_and_unpack(data, data[:tag_end], signer, spec, bool(signed), tag_end)


def station_first_sequence(unix_time_s: float) -> int:
    """A first sequence for a station (re)started at `unix_time_s`: Unix milliseconds mod 2**32.

    It stays ahead of the previous run as long as that run sent under 1000 frames/s, so a device
    that kept its replay state accepts the restarted station (for 24 days: the half window).
    """
    return int(unix_time_s * 1000) % _SEQ_MOD


class Codec:
    """Encoder with its own sequence counter, and decoder with a replay window per sender.

    `key` (32 bytes) signs every frame sent and makes unsigned frames refused. `first_sequence`
    lets a restarted station continue above its previous run (e.g. derived from Unix time in ms),
    since a peer keeps refusing sequences it has already seen from this sender id. `max_peers`
    bounds how many senders' replay state is kept (None: all 256 ids); a new sender beyond it is
    refused (TOO_MANY_SENDERS) until `reset_peer` frees a place, never admitted by forgetting one.
    `native=False` keeps this codec on the Python paths even where the C fast path is built
    (`native.status()`); frames and verdicts are the same either way. `boot_id` binds it to the
    session of that device boot at once (a device's own codec); a station calls `bind` when it
    accepts an Identity answering its Hello (see `session.py`).
    """

    def __init__(
        self,
        sender_id: int,
        key: bytes | None = None,
        *,
        first_sequence: int = 0,
        max_peers: int | None = None,
        native: bool = True,
        boot_id: int | None = None,
    ):
        if not 0 <= sender_id <= 255:
            raise ValueError(f"sender_id {sender_id} outside 0..255")
        if not 0 <= first_sequence < _SEQ_MOD:
            raise ValueError(f"first_sequence {first_sequence} outside 0..2**32-1")
        if max_peers is not None and max_peers < 1:
            raise ValueError(f"max_peers {max_peers}; expected at least 1 (or None)")
        self.max_peers = max_peers
        self.sender_id = sender_id
        self._signer = _Signer(key) if key is not None else None
        self._session_signer: _Signer | None = None
        """Signs and verifies every frame but Hello and Identity; None until `bind`."""
        self.boot_id: int | None = None
        """The device boot whose session this codec speaks (None: not bound yet)."""
        self._native_module = _NATIVE if native else None
        self._encoders = {
            cls: fn for (cls, signed), fn in _FAST_ENCODE.items() if signed == (key is not None)
        }
        # The sequence counter: `next` on an itertools.count is one C call, atomic under the GIL,
        # so encoders on several threads never share a number without a lock (a lock's acquire
        # and release make a call after a sleep dearer: docs/experiments.md, Codec fast path).
        # Taken modulo 2**32 when used.
        self._sequences = itertools.count(first_sequence)
        # The C fast path (see `native`) unless asked not to (comparisons) or not built.
        self._native = self._native_module.Key(key) if self._native_module is not None else None
        self._native_session: Any = None
        if key is None:  # unsigned: one (absent) key for every frame, no sessions
            self._session_signer, self._native_session = None, self._native
        self._peers: dict[int, tuple[int, int]] = {}
        self._lock = threading.Lock()
        if boot_id is not None:
            self.bind(boot_id)

    def bind(self, boot_id: int) -> None:
        """Speak the session of device boot `boot_id` from now on (frames but Hello and Identity
        are signed and verified with its session key); the replay state is kept."""
        if not 0 <= boot_id <= 0xFFFFFFFF:
            raise ValueError(f"boot_id {boot_id} outside 0..2**32-1")
        self.boot_id = boot_id
        if self._signer is None:
            return
        key = self._signer.session_key(boot_id)
        self._session_signer = _Signer(key)
        native = self._native_module
        self._native_session = native.Key(key) if native is not None else None

    def _signer_for(self, bound: bool) -> Any:
        if self._signer is None or not bound:
            return self._signer
        return self._session_signer if self._session_signer is not None else _NO_SESSION

    @property
    def signed(self) -> bool:
        return self._signer is not None

    @property
    def next_sequence(self) -> int:
        """The sequence number the next `encode` will use."""
        # itertools.count cannot be peeked at; its repr is "count(N)" for an int N.
        return int(repr(self._sequences)[6:-1]) & 0xFFFFFFFF

    def encode(self, message: Any, *, timestamp_us: int) -> bytes:
        """A frame for `message` with the next sequence number (wraps at 2**32); EncodeError
        for a bound message before `bind` (the sequence number is then not used up)."""
        bound = type(message) not in _SESSION_FREE_CLASSES
        signer = self._signer_for(bound)
        if signer is _NO_SESSION:
            return _encode_any(message, self.sender_id, 0, timestamp_us, signer)  # raises
        sequence = next(self._sequences) & 0xFFFFFFFF
        native = self._native_session if bound else self._native
        if native is not None:
            frame = native.encode(message, self.sender_id, sequence, timestamp_us)
            if frame is not None:
                return frame
        # `_encode` inlined, with this codec's own table: on the latency path (a call after a
        # sleep, cold caches) every call and lookup spared is worth a fraction of a microsecond.
        fast = self._encoders.get(type(message))
        if fast is not None:
            frame = fast(message, self.sender_id, sequence, timestamp_us, signer)
            if frame is not None:
                return frame
        return _encode_any(message, self.sender_id, sequence, timestamp_us, signer)

    def decode(self, data: bytes | bytearray | memoryview) -> Frame:
        """The checked frame; raises a DecodeError subclass (never anything else) on refusal."""
        # The usual frame (a known sender's next one) in one generated function that checks it,
        # updates the replay window and builds the Frame (see `fastpath`): on the latency path
        # (a call after a sleep, cold caches) every call and lookup spared is worth a fraction
        # of a microsecond. Anything else (None) is decided, and refused, below.
        bound = len(data) <= 4 or data[4] not in _SESSION_FREE_IDS
        native = self._native_session if bound else self._native
        if native is not None:
            # The C fast path checks and builds the frame; the replay check is fastpath's
            # `_REPLAY` written out on the Header's fields (a call here would cost a frame).
            frame = native.decode(data)
            if frame is None:
                return self._decode_any(data)
            header = frame.header
            sender = header.sender_id
            if sender != self.sender_id:
                with self._lock:
                    last = self._peers.get(sender)
                    if last is not None:
                        sequence, timestamp_us = header.sequence, header.timestamp_us
                        ahead = (sequence - last[0]) & 0xFFFFFFFF
                        if 0 < ahead < 0x80000000 and timestamp_us >= last[1]:
                            self._peers[sender] = (sequence, timestamp_us)
                            return frame
            return self._decode_any(data)
        fast = _FAST_DECODE_REPLAY.get(data[:5]) if type(data) is bytes else None
        if fast is not None:
            frame = fast(data, self)
            if frame is not None:
                return frame
        return self._decode_any(data)

    def _decode_any(self, data: bytes | bytearray | memoryview) -> Frame:
        """`decode` for any frame: every check, the replay window, the documented errors."""
        bound = len(data) <= 4 or data[4] not in _SESSION_FREE_IDS
        frame = _decode(data, self._signer_for(bound))
        header = frame.header
        sender, sequence, timestamp_us = header.sender_id, header.sequence, header.timestamp_us
        if sender == self.sender_id:
            raise SenderError(
                Reject.REFLECTED,
                f"{type(frame.message).__name__} carries this side's own sender id "
                f"{sender}: a reflected (echoed) frame",
            )
        with self._lock:
            last = self._peers.get(sender)
            if last is None:
                if self.max_peers is not None and len(self._peers) >= self.max_peers:
                    raise SenderError(
                        Reject.TOO_MANY_SENDERS,
                        f"{type(frame.message).__name__} from new sender {sender} "
                        f"refused: the replay state of {self.max_peers} senders is kept and "
                        "none is forgotten (reset_peer frees a place)",
                    )
            else:
                last_sequence, last_timestamp_us = last
                ahead = (sequence - last_sequence) % _SEQ_MOD
                if ahead == 0 or ahead >= _SEQ_HALF:
                    raise ReplayError(
                        f"{type(frame.message).__name__} from sender {sender} replayed "
                        f"or too old: sequence {sequence}, last accepted {last_sequence}",
                        frame,
                    )
                if timestamp_us < last_timestamp_us:
                    raise ReplayError(
                        f"{type(frame.message).__name__} from sender {sender} is older "
                        f"than the last accepted: timestamp {timestamp_us} us < "
                        f"{last_timestamp_us} us",
                        frame,
                    )
            self._peers[sender] = (sequence, timestamp_us)
        return frame

    def reset_peer(self, sender_id: int) -> None:
        """Forget the replay state of `sender_id` (it rebooted, proven by a fresh Identity)."""
        with self._lock:
            self._peers.pop(sender_id, None)

    def accept_reboot(self, error: ReplayError, hello_nonce: int) -> Frame | None:
        """The frame of `error` if it is an Identity answering our Hello(nonce=hello_nonce).

        A rebooted device starts its sequence again, so its frames look replayed. An Identity
        that echoes the nonce of a Hello we just sent cannot be an old recording (on a signed
        link), so its sender's replay window restarts from it. Otherwise None.
        """
        frame = error.frame
        message = frame.message
        if (
            not hello_nonce
            or not isinstance(message, Identity)
            or message.hello_nonce != hello_nonce
        ):
            return None
        with self._lock:
            self._peers[frame.header.sender_id] = (frame.header.sequence, frame.header.timestamp_us)
        return frame

    def last_accepted(self, sender_id: int) -> tuple[int, int] | None:
        """(sequence, timestamp_us) of the last frame accepted from `sender_id`, if any."""
        with self._lock:
            return self._peers.get(sender_id)
