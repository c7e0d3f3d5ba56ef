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
import threading
from pathlib import Path

import pytest

from firmware_protocol import codec as codec_module
from firmware_protocol import schema
from firmware_protocol.codec import DecodeError, EncodeError, Frame
from firmware_protocol.messages import MESSAGES, Setpoint
from firmware_protocol.session import session_key
from firmware_protocol.wire import F32_MAX

VECTORS = json.loads((Path(codec_module.__file__).with_name("golden_vectors.json")).read_text())
KEY = bytes.fromhex(VECTORS["test_key_hex"])
BOOT = 0x5EED1234  # the device boot whose session these codecs speak
SIGNER = codec_module._Signer(KEY)
SESSION_SIGNER = codec_module._Signer(session_key(KEY, BOOT))


def signer_for(data: bytes) -> codec_module._Signer:
    """The signer that verifies this frame in the session of BOOT: the vehicle key's for Hello
    and Identity, the session key's for the rest (firmware_protocol/session.py)."""
    free = len(data) > 4 and data[4] in codec_module._SESSION_FREE_IDS
    return SIGNER if free else SESSION_SIGNER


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
            prefix = bytes([0x52, 0x47, schema.PROTOCOL_VERSION, flags, spec.msg_id])
            assert prefix in codec_module._FAST_DECODE
            has_arrays = any(f.count != 1 for f in spec.fields)
            assert ((spec.cls, bool(flags)) in codec_module._FAST_ENCODE) is not has_arrays


@pytest.mark.parametrize("keyed", [True, False], ids=["key", "no-key"])
def test_golden_frames_decode_the_same_on_both_paths_and_valid_ones_take_the_fast_one(keyed):
    taken = 0
    for data in _golden_frames():
        signer = signer_for(data) if keyed else None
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


def _awkward_message(rng: random.Random) -> tuple:
    """(spec, message, (sender_id, sequence, timestamp_us)) with now and then awkward values."""
    spec = rng.choice(list(MESSAGES.values()))
    message = object.__new__(spec.cls)  # bypass __init__: frozen dataclasses allow any value
    for name, value in _awkward_values(spec, rng).items():
        object.__setattr__(message, name, value)
    header = (
        rng.choice([0, 7, 255, 256, -1]),
        rng.choice([0, 1, 2**32 - 1, 2**32]),
        rng.choice([0, 123456789, 2**64 - 1, 2**64]),
    )
    return spec, message, header


def test_random_and_awkward_messages_encode_to_the_same_bytes_or_error_on_both_paths():
    rng = random.Random(7)
    fast_frames = 0
    for _ in range(3000):
        spec, message, header = _awkward_message(rng)
        signer = rng.choice([SIGNER, None])
        general = _outcome(codec_module._encode_any, message, *header, signer)
        assert _outcome(codec_module._encode, message, *header, signer) == general
        fast = codec_module._FAST_ENCODE.get((spec.cls, signer is not None))
        if fast is not None:
            result = fast(message, *header, signer)
            assert result is None or result == general
            fast_frames += result is not None
    assert fast_frames > 500


def _mutated_frames(rng: random.Random, count: int):
    """`count` golden frames each with 1-3 bit flips, cuts or appended bytes."""
    frames = _golden_frames()
    for _ in range(count):
        data = bytearray(rng.choice(frames))
        for _ in range(rng.randint(1, 3)):
            kind = rng.random()
            if kind < 0.6 and data:
                data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
            elif kind < 0.8:
                del data[rng.randrange(len(data) + 1) :]
            else:
                data += bytes([rng.randrange(256)])
        yield bytes(data)


def test_mutated_frames_get_the_same_verdict_on_both_paths():
    for data in _mutated_frames(random.Random(11), 20000):
        for signer in (signer_for(data), None):
            general = _outcome(codec_module._decode_checked, data, signer)
            assert _outcome(codec_module._decode, data, signer) == general


def test_a_codec_encodes_and_decodes_a_signed_setpoint_through_the_fast_path():
    station, device = (
        codec_module.Codec(1, key=KEY, boot_id=BOOT),
        codec_module.Codec(2, key=KEY, boot_id=BOOT),
    )
    setpoint = Setpoint(thrust_gf=12.5, delta_x_mm=-3.25, delta_y_mm=4.5, valid_for_ms=250)
    data = station.encode(setpoint, timestamp_us=99)
    assert data == codec_module._encode_any(setpoint, 1, 0, 99, SESSION_SIGNER)
    frame = device.decode(data)
    assert frame == codec_module._decode_checked(data, SESSION_SIGNER)
    assert frame.message == setpoint and frame.header.sequence == 0


def _replay_stream(rng: random.Random) -> list[bytes]:
    """Signed frames from four senders (one of them the decoder's own id) in a shuffled order,
    with repeats, and timestamps that now and then go backwards."""
    encoders = [
        codec_module.Codec(sender, key=KEY, first_sequence=rng.choice([0, 2**32 - 5]), boot_id=BOOT)
        for sender in (1, 2, 3, 9)
    ]
    order = []
    for i in range(60):
        message = Setpoint(thrust_gf=float(i), delta_x_mm=0.0, delta_y_mm=1.0, valid_for_ms=5)
        timestamp_us = 1000 + i * 10 - (25 if rng.random() < 0.1 else 0)
        order += [encoder.encode(message, timestamp_us=timestamp_us) for encoder in encoders]
    for i in rng.sample(range(len(order) - 5), 20):
        order[i], order[i + 5] = order[i + 5], order[i]  # reordered
    for i in rng.sample(range(len(order)), 40):
        order.insert(i, order[max(0, i - rng.randint(1, 8))])  # repeats (replays)
    return order


@pytest.mark.parametrize("max_peers", [None, 2])
def test_the_replay_checking_fast_decoder_gives_the_general_paths_verdicts_and_state(max_peers):
    rng = random.Random(max_peers or 5)
    fast, general = (
        codec_module.Codec(9, key=KEY, max_peers=max_peers, boot_id=BOOT) for _ in range(2)
    )
    accepted = taken = 0
    for data in _replay_stream(rng):
        expected = _outcome(general._decode_any, data)
        prefix_decoder = codec_module._FAST_DECODE_REPLAY[data[:5]]
        before = {s: fast.last_accepted(s) for s in range(256)}
        took = prefix_decoder(data, fast)  # the fast decoder alone, on `fast`'s own state
        if took is None:
            assert {s: fast.last_accepted(s) for s in range(256)} == before  # nothing changed
            assert _outcome(fast.decode, data) == expected
        else:
            assert took == expected
            taken += 1
        accepted += isinstance(expected, Frame)
        assert fast._peers == general._peers
    assert taken > 50 and accepted > taken  # usual frames fast; first of each sender general


def test_encoders_on_several_threads_never_share_a_sequence_and_the_counter_wraps():
    codec = codec_module.Codec(1, key=KEY, first_sequence=2**32 - 3000, boot_id=BOOT)
    setpoint = Setpoint(thrust_gf=1.0, delta_x_mm=0.0, delta_y_mm=0.0, valid_for_ms=5)
    frames: list[list[bytes]] = [[] for _ in range(4)]

    def encode_many(out: list[bytes]) -> None:
        for _ in range(1500):
            out.append(codec.encode(setpoint, timestamp_us=1))

    threads = [threading.Thread(target=encode_many, args=(out,)) for out in frames]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    sequences = [
        codec_module.decode_frame(f, key=KEY, boot_id=BOOT).header.sequence
        for o in frames
        for f in o
    ]
    expected = {(2**32 - 3000 + i) % 2**32 for i in range(6000)}
    assert len(sequences) == 6000 and set(sequences) == expected
    assert codec.next_sequence == 3000
