"""Per-message encode and decode functions for the common case, generated once at import.

Why: a station sends a setpoint and reads a frame every few milliseconds, sleeping in between, so
each call runs with cold caches, where every Python function call and attribute lookup costs
several times its tight-loop figure. The general path (`codec._encode_checked`,
`codec._decode_checked`) walks the message spec field by field through a few layers of helpers;
the functions here do one message type's whole job in one frame: one struct call for header and
payload, the CRC, the HMAC, and for decoding the value checks and the objects, built in place.
That makes both calls cheaper, after a sleep as in a tight loop (docs/experiments.md, Codec fast
path). A C codec through ctypes would not beat it: one ctypes call of a trivial C function
already costs about as much in the same cold conditions, before any Python object is built.

They never decide anything the general path would decide differently: each returns None whenever
anything is unusual (a value of another type, out of range, a CRC or tag that does not verify, a
frame not signed as the key requires, a non-finite float, an enum value without a member), and
the caller then runs the general path, which produces the same bytes or raises the documented
error with its reason. tests/unit/test_protocol_fastpath.py checks that over the golden vectors,
random messages and mutated frames.

Where a C compiler is available the codec goes one step further: the same common case as one C
call per frame (native_codec.c, loaded by native.py, its layouts from `native_layouts` below), a
CPython extension rather than ctypes. These functions remain the fallback, and the general path
remains the judge of everything either declines.

`Signer` (HMAC-SHA256 with precomputed pad states) lives here because the generated code copies
its two hash states directly.
"""

from __future__ import annotations

import dataclasses
import hashlib
import hmac
import importlib
import math
import struct
import zlib
from collections.abc import Callable
from typing import Any

from firmware_protocol.messages import MESSAGES
from firmware_protocol.schema import (
    CRC_BYTES,
    CRC_SEED,
    FLAG_SIGNED,
    HEADER,
    HEADER_BYTES,
    KEY_BYTES,
    MAGIC,
    PROTOCOL_VERSION,
    TAG_BYTES,
)
from firmware_protocol.session import SESSION_FREE, SESSION_LABEL
from firmware_protocol.wire import F32_MAX, MessageSpec

CRC_RESIDUE = 0x2144DF1C  # CRC-32/ISO-HDLC of any data followed by its own CRC (little-endian)


def _builtin_sha256() -> Any:
    """CPython's own SHA-256 constructor (see Signer), else hashlib's (OpenSSL)."""
    # Both are standard-library extension modules; the name changed in 3.12.
    for name in ("_sha2", "_sha256"):
        try:
            return importlib.import_module(name).sha256
        except ImportError:
            continue
    return hashlib.sha256  # a build without the built-in hashes


_sha256 = _builtin_sha256()


class Signer:
    """HMAC-SHA256 with the key's pad blocks hashed once (faster than hmac.digest, which hashes
    them for every tag).

    The hash is CPython's own SHA-256 when it has one: as fast as OpenSSL's on our short frames
    and cheaper for a call with cold caches (a frame every 25 ms), since copying its state is a
    plain memory copy instead of OpenSSL's EVP dispatch (docs/experiments.md, Codec fast path).
    Same digest either way.
    """

    __slots__ = ("inner", "outer")

    def __init__(self, key: bytes) -> None:
        if not isinstance(key, bytes | bytearray) or len(key) != KEY_BYTES:
            raise ValueError(f"a protocol key is {KEY_BYTES} bytes, got {key!r:.20}")
        block = bytes(key).ljust(64, b"\0")
        self.inner = _sha256(bytes(b ^ 0x36 for b in block))
        self.outer = _sha256(bytes(b ^ 0x5C for b in block))

    def digest(self, data: bytes | memoryview) -> bytes:
        """The whole HMAC-SHA256 of `data` (32 bytes)."""
        inner = self.inner.copy()
        inner.update(data)
        outer = self.outer.copy()
        outer.update(inner.digest())
        return outer.digest()

    def tag(self, data: bytes | memoryview) -> bytes:
        return self.digest(data)[:TAG_BYTES]

    def session_key(self, boot_id: int) -> bytes:
        """`session.session_key` of this signer's key, from its pads (the key is not kept)."""
        return self.digest(SESSION_LABEL + boot_id.to_bytes(4, "little"))


# The HMAC of `body` into `tag`, inlined in every generated function (a call costs a frame).
_HMAC = """\
    inner = signer.inner.copy()
    inner.update(body)
    outer = signer.outer.copy()
    outer.update(inner.digest())
"""


# The replay check of `Codec.decode` for the usual frame only: a known sender other than this
# codec, whose frame is newer in sequence (1..2**31-1 ahead, mod 2**32) and not older in time.
# Anything else (own id, a new sender, a replay) returns None before any state changes, and the
# codec's general path then decides and raises. raw[4], raw[6], raw[7]: sender, sequence, time.
_REPLAY = """\
    sender = raw[4]
    if sender == codec.sender_id:
        return None
    with codec._lock:
        last = codec._peers.get(sender)
        if last is None:
            return None
        ahead = (raw[6] - last[0]) & 0xFFFFFFFF
        if not 0 < ahead < 0x80000000 or raw[7] < last[1]:
            return None
        codec._peers[sender] = (raw[6], raw[7])
"""


def _float_check(names: list[str]) -> str:
    """An expression true iff the float values `names` are all finite.

    A sum of float32 values cannot overflow a double, so it is finite iff every term is."""
    return f"_isfinite({' + '.join(names)})" if names else "True"


def _encoder_source(spec: MessageSpec, signed: bool) -> str:
    names = [f"v{i}" for i in range(len(spec.fields))]
    floats = [n for n, f in zip(names, spec.fields, strict=True) if f.code == "f"]
    lines = [f"def encode_{spec.name}_{int(signed)}(message, sender_id, sequence, ts, signer):"]
    if names:
        lines.append(f"    {', '.join(names)} = _get(message)")  # one name: a bare value
        # Exactly the declared types (no bool for an int, no int for a float: the general path
        # decides those), and floats whose magnitudes sum to at most F32_MAX (finite, in range).
        checks = [f"type({n}) is _t{i}" for i, n in enumerate(names)]
        if floats:
            checks.append(f"{' + '.join(f'abs({n})' for n in floats)} <= {F32_MAX!r}")
        lines.append(f"    if not ({' and '.join(checks)}):")
        lines.append("        return None")
    args = ", ".join([f"{MAGIC!r}", str(PROTOCOL_VERSION), str(FLAG_SIGNED if signed else 0)])
    args += f", {spec.msg_id}, sender_id, {spec.size}, sequence, ts"
    lines += [
        "    try:",
        f"        body = _pack({args}{''.join(', ' + n for n in names)})",
        "    except (_struct_error, OverflowError):",
        "        return None",
        f"    body += _crc_pack(_crc32(body, {CRC_SEED}))",
    ]
    if signed:
        lines += [_HMAC.rstrip("\n"), f"    return body + outer.digest()[:{TAG_BYTES}]"]
    else:
        lines.append("    return body")
    return "\n".join(lines) + "\n"


def _decoder_source(spec: MessageSpec, signed: bool, replay: bool = False) -> str:
    """``decode_<name>_<signed>(data, signer)``, or with `replay` ``decode_<name>_<signed>r(data,
    codec)``: the same checks followed by the replay check of `Codec.decode` on the codec's own
    state (see `_REPLAY`)."""
    size = HEADER_BYTES + spec.size + CRC_BYTES + (TAG_BYTES if signed else 0)
    signed_end = HEADER_BYTES + spec.size + CRC_BYTES
    # The replay variant takes its signer from the codec: a bound message's is the session's.
    which = "_signer" if spec.name in SESSION_FREE else "_session_signer"
    head = f"(data, codec):\n    signer = codec.{which}" if replay else "(data, signer):"
    lines = [
        f"def decode_{spec.name}_{int(signed)}{'r' if replay else ''}{head}",
        f"    if len(data) != {size} or data[6] != {spec.size}:",
        "        return None",
    ]
    if signed:
        lines += [
            "    if signer is None:",
            "        return None",
            f"    body = data[:{signed_end}]",
            f"    if _crc32(body, {CRC_SEED}) != {CRC_RESIDUE}:",
            "        return None",
            _HMAC.rstrip("\n"),
            f"    if not _compare(outer.digest()[:{TAG_BYTES}], data[{signed_end}:]):",
            "        return None",
        ]
    else:
        lines += [
            "    if signer is not None:",
            "        return None",
            f"    if _crc32(data, {CRC_SEED}) != {CRC_RESIDUE}:",
            "        return None",
        ]
    lines.append("    raw = _unpack(data)")
    index, args, floats = 8, [], []  # struct values 0..7 are the header's
    for i, f in enumerate(spec.fields):
        if f.count != 1:
            args.append(f"raw[{index}:{index + f.count}]")
        elif f.enum is not None:
            lines += [f"    e{i} = _members{i}.get(raw[{index}])", f"    if e{i} is None:"]
            lines.append("        return None")
            args.append(f"e{i}")
        else:
            args.append(f"raw[{index}]")
        if f.code == "f":
            floats += [f"raw[{j}]" for j in range(index, index + f.count)]
        index += f.count
    if floats:
        lines += [f"    if not {_float_check(floats)}:", "        return None"]
    if replay:
        lines.append(_REPLAY.rstrip("\n"))
    # The three objects built in place, each slot set by its descriptor (as `fast_constructor`
    # does, without its call): Header(version, msg_id, flags, sender_id, sequence,
    # timestamp_us, payload_len), the message, Frame(header, message).
    header = ["raw[1]", "raw[3]", "raw[2]", "raw[4]", "raw[6]", "raw[7]", "raw[5]"]
    for name, values in (("header", header), ("message", args), ("frame", ["header", "message"])):
        lines.append(f"    {name} = _new(_{name}_cls)")
        lines += [f"    _{name}_set{i}({name}, {value})" for i, value in enumerate(values)]
    lines.append("    return frame")
    return "\n".join(lines) + "\n"


def _slot_setters(name: str, cls: type) -> dict[str, Any]:
    """The class as ``_<name>_cls`` and its fields' slot setters as ``_<name>_set<i>``."""
    scope: dict[str, Any] = {f"_{name}_cls": cls}
    for i, f in enumerate(dataclasses.fields(cls)):
        scope[f"_{name}_set{i}"] = cls.__dict__[f.name].__set__
    return scope


def _scope(spec: MessageSpec, header_cls: type, frame_cls: type) -> dict[str, Any]:
    whole = struct.Struct(HEADER.format + spec.layout.format.lstrip("<"))
    plan = spec._plan
    scope: dict[str, Any] = {
        "_new": object.__new__,
        **_slot_setters("header", header_cls),
        **_slot_setters("message", spec.cls),
        **_slot_setters("frame", frame_cls),
        "_pack": whole.pack,
        "_unpack": whole.unpack_from,
        "_crc_pack": struct.Struct("<I").pack,
        "_crc32": zlib.crc32,
        "_compare": hmac.compare_digest,
        "_isfinite": math.isfinite,
        "_struct_error": struct.error,
        "_get": plan.getter,
    }
    for i, (f, expected) in enumerate(zip(spec.fields, plan.types, strict=True)):
        scope[f"_t{i}"] = expected
        if f.enum is not None:
            scope[f"_members{i}"] = f.enum._value2member_map_
    return scope


def build_tables(
    header_cls: type, frame_cls: type
) -> tuple[dict[tuple[type, bool], Callable], dict[bytes, Callable], dict[bytes, Callable]]:
    """(encoders, decoders, replay_decoders): encoders by (message class, signed) for messages
    without arrays; decoders ``(data, signer)`` and replay-checking decoders ``(data, codec)`` by
    the frame's first five bytes (magic, version, flags, msg_id), for every message.
    `header_cls` and `frame_cls` are the codec's slotted Header and Frame dataclasses."""
    encoders: dict[tuple[type, bool], Callable] = {}
    decoders: dict[bytes, Callable] = {}
    replay_decoders: dict[bytes, Callable] = {}
    for spec in MESSAGES.values():
        scope = _scope(spec, header_cls, frame_cls)
        for signed in (False, True):
            flags = FLAG_SIGNED if signed else 0
            sources = [_decoder_source(spec, signed), _decoder_source(spec, signed, replay=True)]
            if all(f.count == 1 for f in spec.fields):
                sources.append(_encoder_source(spec, signed))
            for source in sources:
                exec(source, scope)  # noqa: S102 - generated from the message specs, not input
            prefix = MAGIC + bytes([PROTOCOL_VERSION, flags, spec.msg_id])
            decoders[prefix] = scope[f"decode_{spec.name}_{int(signed)}"]
            replay_decoders[prefix] = scope[f"decode_{spec.name}_{int(signed)}r"]
            if len(sources) == 3:
                encoders[(spec.cls, signed)] = scope[f"encode_{spec.name}_{int(signed)}"]
    return encoders, decoders, replay_decoders


def native_layouts(header_cls: type, frame_cls: type) -> tuple:
    """The arguments of the C fast path's `setup` (see native_codec.c): the Header and Frame
    classes with their slot descriptors, and per message (msg_id, class, payload size, fields),
    each field (struct code, count, slot descriptor, enum type or None, value -> member or None).
    """

    def descriptors(cls: type) -> tuple:
        return tuple(cls.__dict__[f.name] for f in dataclasses.fields(cls))

    messages = tuple(
        (
            spec.msg_id,
            spec.cls,
            spec.size,
            tuple(
                (
                    f.code,
                    f.count,
                    spec.cls.__dict__[f.name],
                    f.enum,
                    None if f.enum is None else dict(f.enum._value2member_map_),
                )
                for f in spec.fields
            ),
        )
        for spec in MESSAGES.values()
    )
    return header_cls, descriptors(header_cls), frame_cls, descriptors(frame_cls), messages
