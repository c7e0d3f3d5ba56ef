"""The generated per-message fast paths (firmware_protocol.fastpath) change no verdict.

Each fast function may only return what the general, field-by-field path returns (the same bytes,
the same Frame) or None; on anything unusual the codec falls back to the general path. These
tests compare both paths on the golden vectors, on random and awkward messages and on mutated
frames, and check that the fast paths are really taken for ordinary frames.
"""

from __future__ import annotations

import json
import math
import random
from pathlib import Path

import pytest

from firmware_protocol import codec as codec_module
from firmware_protocol.codec import DecodeError, EncodeError, Frame
from firmware_protocol.messages import MESSAGES, Setpoint
from firmware_protocol.wire import F32_MAX

VECTORS = json.loads((Path(codec_module.__file__).with_name("golden_vectors.json")).read_text())
KEY = bytes.fromhex(VECTORS["test_key_hex"])
SIGNER = codec_module._Signer(KEY)
# Rounds to F32_MAX as a float32, so struct packs it, yet it is out of range: refused.
ABOVE_F32_MAX = math.nextafter(F32_MAX, math.inf)


def _outcome(function, *args):
    """What a call returns, or the refusal it raises (type, reason, message)."""
    try:
        return function(*args)
    except (DecodeError, EncodeError) as exc:
        return type(exc), getattr(exc, "reason", None), str(exc)


def _golden_frames() -> list[bytes]:
    return [bytes.fromhex(f["hex"]) for v in VECTORS["vectors"] for f in v["frames"]]


def test_every_message_has_a_decoder_and_every_message_without_arrays_an_encoder():
    for spec in MESSAGES.values():
        for flags in (0, 1):
            assert bytes([0x52, 0x47, 1, flags, spec.msg_id]) in codec_module._FAST_DECODE
            has_arrays = any(f.count != 1 for f in spec.fields)
            assert ((spec.cls, bool(flags)) in codec_module._FAST_ENCODE) is not has_arrays


@pytest.mark.parametrize("signer", [SIGNER, None], ids=["key", "no-key"])
def test_golden_frames_decode_the_same_on_both_paths_and_valid_ones_take_the_fast_one(signer):
    taken = 0
    for data in _golden_frames():
        general = _outcome(codec_module._decode_checked, data, signer)
        assert _outcome(codec_module._decode, data, signer) == general
        fast = codec_module._FAST_DECODE.get(data[:5])
        result = fast(data, signer) if fast is not None else None
        if isinstance(general, Frame):
            assert result == general
            taken += 1
        else:
            assert result is None
    assert taken >= 10  # both key settings accept at least the vectors signed (or not) for them


def _awkward_values(spec, rng: random.Random) -> dict:
    """Field values for `spec`, now and then of a kind the fast path must leave alone."""
    values = {}
    for f in spec.fields:

        def one(f=f):
            pick = rng.random()
            if f.enum is not None:
                return rng.choice([*f.enum, 0, 1, 250]) if pick < 0.2 else rng.choice(list(f.enum))
            if f.code == "f":
                if pick < 0.1:
                    return rng.choice(
                        [math.nan, math.inf, -math.inf, F32_MAX, -F32_MAX, ABOVE_F32_MAX, 1e39]
                    )
                if pick < 0.15:
                    return rng.choice([1, True, "x"])  # an int, a bool, not a number
                return rng.uniform(-1e6, 1e6)
            size = {"B": 8, "H": 16, "I": 32, "Q": 64}[f.code]
            if pick < 0.1:
                return rng.choice([-1, 2**size, True, 1.0])
            return rng.randrange(2**size)

        values[f.name] = tuple(one() for _ in range(f.count)) if f.count != 1 else one()
    return values


def test_random_and_awkward_messages_encode_to_the_same_bytes_or_error_on_both_paths():
    rng = random.Random(7)
    fast_frames = 0
    for _ in range(3000):
        spec = rng.choice(list(MESSAGES.values()))
        message = object.__new__(spec.cls)  # bypass __init__: frozen dataclasses allow any value
        for name, value in _awkward_values(spec, rng).items():
            object.__setattr__(message, name, value)
        signer = rng.choice([SIGNER, None])
        header = (
            rng.choice([0, 7, 255, 256, -1]),
            rng.choice([0, 1, 2**32 - 1, 2**32]),
            rng.choice([0, 123456789, 2**64 - 1, 2**64]),
        )
        general = _outcome(codec_module._encode_any, message, *header, signer)
        assert _outcome(codec_module._encode, message, *header, signer) == general
        fast = codec_module._FAST_ENCODE.get((spec.cls, signer is not None))
        if fast is not None:
            result = fast(message, *header, signer)
            assert result is None or result == general
            fast_frames += result is not None
    assert fast_frames > 500


def test_mutated_frames_get_the_same_verdict_on_both_paths():
    rng = random.Random(11)
    frames = _golden_frames()
    for _ in range(20000):
        data = bytearray(rng.choice(frames))
        for _ in range(rng.randint(1, 3)):
            kind = rng.random()
            if kind < 0.6 and data:
                data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
            elif kind < 0.8:
                del data[rng.randrange(len(data) + 1) :]
            else:
                data += bytes([rng.randrange(256)])
        data = bytes(data)
        for signer in (SIGNER, None):
            general = _outcome(codec_module._decode_checked, data, signer)
            assert _outcome(codec_module._decode, data, signer) == general


def test_a_codec_encodes_and_decodes_a_signed_setpoint_through_the_fast_path():
    station, device = codec_module.Codec(1, key=KEY), codec_module.Codec(2, key=KEY)
    setpoint = Setpoint(thrust_gf=12.5, delta_x_mm=-3.25, delta_y_mm=4.5, valid_for_ms=250)
    data = station.encode(setpoint, timestamp_us=99)
    assert data == codec_module._encode_any(setpoint, 1, 0, 99, SIGNER)
    frame = device.decode(data)
    assert frame == codec_module._decode_checked(data, SIGNER)
    assert frame.message == setpoint and frame.header.sequence == 0
