"""Property tests: every message round-trips, and no byte string makes the decoder raise anything
but DecodeError (random bytes, and valid frames mutated)."""

from __future__ import annotations

import dataclasses
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_protocol import codec as codec_module
from firmware_protocol.codec import (
    Codec,
    DecodeError,
    EncodeError,
    Frame,
    decode_frame,
    encode_frame,
)
from firmware_protocol.messages import MESSAGES
from firmware_protocol.wire import MessageSpec, WireField, check_fields

KEY = bytes(range(100, 132))
BOOT = 0x5EED1234  # the device boot whose session these codecs speak
FAST = settings(max_examples=150, deadline=None)


def _values(f: WireField) -> st.SearchStrategy:
    if f.enum is not None:
        return st.sampled_from(list(f.enum))
    if f.code == "f":
        return st.floats(allow_nan=False, allow_infinity=False, width=32)
    bits = 8 * struct.calcsize(f.code)
    return st.integers(0, 2**bits - 1)


def _message(spec: MessageSpec) -> st.SearchStrategy:
    fields = {}
    for f in spec.fields:
        value = _values(f)
        fields[f.name] = st.tuples(*[value] * f.count) if f.count != 1 else value
    return st.builds(spec.cls, **fields)


messages = st.sampled_from(list(MESSAGES.values())).flatmap(_message)
headers = st.fixed_dictionaries(
    {
        "sender_id": st.integers(0, 255),
        "sequence": st.integers(0, 2**32 - 1),
        "timestamp_us": st.integers(0, 2**64 - 1),
    }
)


@FAST
@given(message=messages, header=headers, signed=st.booleans())
def test_every_message_round_trips(message, header, signed):
    key = KEY if signed else None
    frame = decode_frame(
        encode_frame(message, key=key, boot_id=BOOT, **header), key=key, boot_id=BOOT
    )
    assert frame.message == message
    assert (frame.header.sender_id, frame.header.sequence, frame.header.timestamp_us) == (
        header["sender_id"],
        header["sequence"],
        header["timestamp_us"],
    )
    assert frame.header.signed is signed


def _decode_only_raises_decode_error(codec: Codec, data: bytes) -> None:
    try:
        result = codec.decode(data)
    except DecodeError as exc:
        assert str(exc) and exc.reason is not None
    else:
        assert isinstance(result, Frame)


@FAST
@given(data=st.binary(max_size=300), signed=st.booleans())
def test_random_bytes_only_raise_decode_error(data, signed):
    _decode_only_raises_decode_error(Codec(9, KEY if signed else None, boot_id=BOOT), data)


@FAST
@given(
    message=messages,
    header=headers,
    signed=st.booleans(),
    edits=st.lists(st.tuples(st.integers(0, 400), st.integers(0, 255)), min_size=1, max_size=4),
    cut=st.integers(0, 400),
    tail=st.binary(max_size=20),
)
def test_mutated_frames_only_raise_decode_error(message, header, signed, edits, cut, tail):
    key = KEY if signed else None
    frame = bytearray(encode_frame(message, key=key, boot_id=BOOT, **header))
    for position, value in edits:
        frame[position % len(frame)] = value
    mutated = bytes(frame[: max(cut, len(frame) // 2)]) + tail
    for codec in (Codec(9, KEY, boot_id=BOOT), Codec(9)):
        _decode_only_raises_decode_error(codec, mutated)


@FAST
@given(spec=st.sampled_from([s for s in MESSAGES.values() if s.fields]), data=st.data())
def test_values_that_do_not_fit_raise_encode_error_naming_the_field(spec, data):
    message = data.draw(_message(spec))
    f = data.draw(st.sampled_from(spec.fields))
    if f.code == "f":
        bad = data.draw(st.sampled_from([float("nan"), float("inf"), 1e39, "1.0"]))
    else:
        bits = 8 * struct.calcsize(f.code)
        bad = data.draw(st.sampled_from([-1, 2**bits, 1.5, None]))
    if f.count != 1:
        bad = (bad,) * f.count
    broken = dataclasses.replace(message, **{f.name: bad})
    with pytest.raises(EncodeError, match=f.name):
        encode_frame(broken, sender_id=1, sequence=0, timestamp_us=0)


def _outcome(decode, data: bytes, signer) -> object:
    try:
        return decode(data, signer)
    except DecodeError as exc:
        return (type(exc), exc.reason, str(exc))


@FAST
@given(
    message=messages,
    header=headers,
    signed=st.booleans(),
    edits=st.lists(st.tuples(st.integers(0, 400), st.integers(0, 255)), max_size=3),
)
def test_fast_decode_path_agrees_with_the_full_check(message, header, signed, edits):
    """The decoder's shortcut for well-formed headers gives the same frame or the same refusal
    (type, reason, text) as the check of every field in the documented order."""
    frame = bytearray(encode_frame(message, key=KEY if signed else None, boot_id=BOOT, **header))
    for position, value in edits:
        frame[position % len(frame)] = value
    data = bytes(frame)
    for signer in (codec_module._Signer(KEY), codec_module._Signer(bytes(32)), None):
        fast = _outcome(codec_module._decode, data, signer)
        assert fast == _outcome(codec_module._decode_checked, data, signer)


def _near_limit_floats() -> st.SearchStrategy:
    limit = 3.4028234663852886e38
    return st.one_of(
        st.floats(allow_nan=True, allow_infinity=True),
        st.sampled_from([limit, -limit, 3.4028235e38, 3.40282357e38, 1e-46, -0.0]),
        st.integers(-(2**70), 2**70),
    )


@FAST
@given(spec=st.sampled_from([s for s in MESSAGES.values() if s.fields]), data=st.data())
def test_fast_pack_path_admits_exactly_what_the_field_checks_admit(spec, data):
    """pack's shortcut never accepts a value the per-field checks refuse, and packs the same."""
    values = {}
    for f in spec.fields:
        if f.code == "f":
            value = data.draw(_near_limit_floats())
        else:
            value = data.draw(st.one_of(_values(f), st.integers(-(2**65), 2**65), st.booleans()))
        values[f.name] = (value,) * f.count if f.count != 1 else value
    message = object.__new__(spec.cls)
    for name, value in values.items():
        object.__setattr__(message, name, value)
    flat = spec.fast_values(message)
    try:
        check_fields(spec, message)
    except ValueError:
        assert flat is None or _struct_refuses(spec, flat)
        with pytest.raises(ValueError):
            spec.pack(message)
    else:
        packed = spec.pack(message)
        if flat is not None:
            assert spec.layout.pack(*flat) == packed


def _struct_refuses(spec: MessageSpec, flat: tuple) -> bool:
    try:
        spec.layout.pack(*flat)
    except (struct.error, OverflowError):
        return True
    return False
