"""The C fast path (firmware_protocol/native_codec.c, built by firmware_protocol.native).

It may only return what the general, field-by-field Python path returns (the same bytes, the
same Frame, with values of the same types) or None, after which the Python paths decide. These
tests compare both on the golden vectors, on random and awkward messages, on mutated frames and
on replayed streams through `Codec`, check the firmware's HMAC against Python's, and check how
the build reports a missing compiler and how it is turned off.
"""

from __future__ import annotations

import hmac
import os
import random
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from firmware_protocol import codec as codec_module
from firmware_protocol import native
from firmware_protocol.codec import Codec, Frame
from firmware_protocol.messages import Setpoint
from firmware_protocol.session import session_key
from tests.unit.test_protocol_fastpath import (
    BOOT,
    KEY,
    SESSION_SIGNER,
    SIGNER,
    _awkward_message,
    _golden_frames,
    _mutated_frames,
    _outcome,
    _replay_stream,
    signer_for,
)

ROOT = Path(__file__).resolve().parents[2]
CAN_BUILD = (
    native._compile_command() is not None
    and (Path(sysconfig.get_paths()["include"]) / "Python.h").exists()
    and os.environ.get("RGBLIMP_NATIVE_CODEC", "1") != "0"
)


def test_the_c_fast_path_is_built_and_used_wherever_it_can_be():
    backend, detail = native.status()
    if CAN_BUILD:
        assert backend == "c", detail
        assert codec_module._NATIVE is not None
        assert Codec(1, key=KEY, boot_id=BOOT)._native is not None
    else:
        assert backend == "python" and codec_module._NATIVE is None
        assert any(word in detail for word in ("compiler", "headers", "turned off")), detail


@pytest.fixture(scope="module")
def c_module():
    if codec_module._NATIVE is None:
        # Only where the test above accepted that it cannot be built (it fails otherwise).
        pytest.skip(f"no C fast path here: {native.status()[1]}")
    return codec_module._NATIVE


def _same_types(a: Frame, b: Frame) -> bool:
    """Equal frames whose values also have the same types (an IntEnum equals its int)."""
    pairs = [(a.header, b.header), (a.message, b.message)]
    return a == b and all(
        type(getattr(x, name)) is type(getattr(y, name)) for x, y in pairs for name in x.__slots__
    )


def _c_keys(c_module) -> dict:
    """The C key of each signer (the vehicle's and the session's)."""
    return {SIGNER: c_module.Key(KEY), SESSION_SIGNER: c_module.Key(session_key(KEY, BOOT))}


@pytest.mark.parametrize("keyed", [True, False], ids=["key", "no-key"])
def test_golden_frames_get_the_general_paths_frame_or_none(c_module, keyed):
    c_keys, unsigned = _c_keys(c_module), c_module.Key(None)
    taken = 0
    for data in _golden_frames():
        signer = signer_for(data) if keyed else None
        general = _outcome(codec_module._decode_checked, data, signer)
        result = (c_keys[signer] if signer is not None else unsigned).decode(data)
        if result is not None:
            assert isinstance(general, Frame) and _same_types(result, general)
            taken += 1
        else:
            assert not isinstance(general, Frame), general  # every valid vector is taken
    assert taken >= 10


def test_random_and_awkward_messages_encode_to_the_general_paths_bytes_or_none(c_module):
    rng = random.Random(17)
    keys = {True: c_module.Key(KEY), False: c_module.Key(None)}
    taken = 0
    for _ in range(4000):
        _, message, header = _awkward_message(rng)
        signed = rng.random() < 0.5
        general = _outcome(codec_module._encode_any, message, *header, SIGNER if signed else None)
        result = keys[signed].encode(message, *header)
        assert result is None or result == general
        taken += result is not None
    assert taken > 500


def test_mutated_frames_are_never_accepted_where_the_general_path_refuses(c_module):
    c_keys = _c_keys(c_module)
    accepted = 0
    for data in _mutated_frames(random.Random(23), 20000):
        signer = signer_for(data)
        for c_key, check in ((c_keys[signer], signer), (c_module.Key(None), None)):
            result = c_key.decode(data)
            if result is not None:
                general = _outcome(codec_module._decode_checked, data, check)
                assert isinstance(general, Frame) and _same_types(result, general)
                accepted += 1
    assert accepted > 20  # the mutations that left a frame intact (cut nothing, say)


@pytest.mark.parametrize("max_peers", [None, 2])
def test_codec_decode_through_c_gives_the_general_paths_verdicts_and_replay_state(
    c_module, max_peers
):
    rng = random.Random(max_peers or 3)
    fast, general = (Codec(9, key=KEY, max_peers=max_peers, boot_id=BOOT) for _ in range(2))
    assert fast._native is not None
    c_key = c_module.Key(session_key(KEY, BOOT))  # the stream is Setpoints: bound frames
    accepted = checked_in_c = 0
    for data in _replay_stream(rng):
        expected = _outcome(general._decode_any, data)
        got = _outcome(fast.decode, data)
        if isinstance(expected, Frame):
            assert _same_types(got, expected)
            accepted += 1
            checked_in_c += c_key.decode(data) is not None
        else:
            assert got == expected
        assert fast._peers == general._peers
    assert accepted > 50 and checked_in_c == accepted


def test_a_codec_round_trip_goes_through_c_and_matches_the_general_path(c_module):
    station, device = Codec(1, key=KEY, boot_id=BOOT), Codec(2, key=KEY, boot_id=BOOT)
    setpoint = Setpoint(thrust_gf=12.5, delta_x_mm=-3.25, delta_y_mm=4.5, valid_for_ms=250)
    data = station.encode(setpoint, timestamp_us=99)
    assert data == codec_module._encode_any(setpoint, 1, 0, 99, SESSION_SIGNER)
    assert data == c_module.Key(session_key(KEY, BOOT)).encode(setpoint, 1, 0, 99)
    frame = device.decode(data)
    assert _same_types(frame, codec_module._decode_checked(data, SESSION_SIGNER))


def test_the_firmwares_hmac_matches_pythons(c_module):
    rng = random.Random(5)
    for length in [0, 1, 55, 56, 63, 64, 65, 119, 120, 200, 1000]:
        key, data = rng.randbytes(32), rng.randbytes(length)
        assert c_module.hmac_sha256(key, data) == hmac.digest(key, data, "sha256")


def test_a_failed_build_says_why_and_leaves_nothing_behind(tmp_path):
    target = tmp_path / "native.so"
    why = native._build([sys.executable, "-c", "import sys; sys.exit('syntax error here')"], target)
    assert why is not None and "build failed" in why and "syntax error here" in why
    why = native._build([str(tmp_path / "no-such-cc")], target)
    assert why is not None and "could not run" in why
    assert list(tmp_path.iterdir()) == []


def _child(env: dict, code: str) -> str:
    result = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ, **env},
        timeout=120,
        check=True,
    )
    return result.stdout.strip()


CHILD = """
from firmware_protocol import native
from firmware_protocol.codec import Codec
from firmware_protocol.messages import Setpoint
a, b = Codec(1, key=bytes(32), boot_id=7), Codec(2, key=bytes(32), boot_id=7)
sp = Setpoint(thrust_gf=1.0, delta_x_mm=2.0, delta_y_mm=3.0, valid_for_ms=4)
assert b.decode(a.encode(sp, timestamp_us=5)).message == sp
print(native.status()[0])
"""


def test_turned_off_the_codec_works_in_python(tmp_path):
    env = {"RGBLIMP_NATIVE_CODEC": "0", "RGBLIMP_CACHE_DIR": str(tmp_path)}
    assert _child(env, CHILD) == "python"
    assert list(tmp_path.iterdir()) == []  # nothing was built


def test_two_processes_building_into_an_empty_cache_at_once_both_load_it(tmp_path):
    if not CAN_BUILD:
        pytest.skip(f"no C fast path here: {native.status()[1]}")
    env = {**os.environ, "RGBLIMP_CACHE_DIR": str(tmp_path), "RGBLIMP_NATIVE_CODEC": "1"}
    children = [
        subprocess.Popen(
            [sys.executable, "-c", CHILD], cwd=ROOT, env=env, stdout=subprocess.PIPE, text=True
        )
        for _ in range(2)
    ]
    outputs = [child.communicate(timeout=120)[0].strip() for child in children]
    assert outputs == ["c", "c"]
    built = [p.name for p in tmp_path.iterdir()]
    assert len(built) == 1 and built[0].startswith("native-codec-"), built


def test_a_cached_build_that_does_not_load_is_rebuilt(tmp_path):
    if not CAN_BUILD:
        pytest.skip(f"no C fast path here: {native.status()[1]}")
    env = {"RGBLIMP_CACHE_DIR": str(tmp_path), "RGBLIMP_NATIVE_CODEC": "1"}
    where = _child(env, "from firmware_protocol import native\nprint(native.status()[1])")
    target = Path(where.removeprefix("compiled (").removesuffix(")"))
    assert target.parent == tmp_path and target.exists()
    target.write_bytes(b"not a shared library")  # damaged on disk, or written by another tool
    assert _child(env, CHILD) == "c"
    assert target.read_bytes() != b"not a shared library"
