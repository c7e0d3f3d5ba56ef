"""The Python decoder against the committed golden vectors, and the drift checks.

The vectors, the C header and the Python definitions must agree: regenerating the vectors or the
generated part of the C files from the current definitions must give the committed files.
"""

from __future__ import annotations

import dataclasses
import json

import pytest

from firmware_protocol import gen_c, gen_vectors, schema
from firmware_protocol.codec import Codec, DecodeError
from firmware_protocol.messages import MESSAGES, Reject

VECTORS = json.loads(gen_vectors.VECTORS_PATH.read_text())
KEY = bytes.fromhex(VECTORS["test_key_hex"])


def _outcomes(vector: dict) -> list[dict]:
    codec = Codec(
        VECTORS["receiver_id"],
        KEY if vector["receiver_has_key"] else None,
        max_peers=VECTORS["receiver_max_peers"],
        boot_id=VECTORS["receiver_boot_id"] if vector.get("receiver_bound", True) else None,
    )
    results = []
    for frame in vector["frames"]:
        try:
            decoded = codec.decode(bytes.fromhex(frame["hex"]))
        except DecodeError as exc:
            results.append({"expect": exc.reason.name})
            continue
        header = {name: getattr(decoded.header, name) for name in frame.get("header", {})}
        results.append(
            {
                "expect": "OK",
                "message": type(decoded.message).__name__,
                "header": header,
                "fields": gen_vectors.field_values(decoded.message),
            }
        )
    return results


@pytest.mark.parametrize("vector", VECTORS["vectors"], ids=lambda v: v["name"])
def test_python_decoder_matches_every_vector(vector):
    expected = [{k: v for k, v in f.items() if k != "hex"} for f in vector["frames"]]
    assert _outcomes(vector) == expected


def test_vectors_cover_every_message_signed_and_unsigned_and_every_reject_reason():
    ok = {(f["message"], v["receiver_has_key"]) for v in VECTORS["vectors"] for f in v["frames"]
          if f["expect"] == "OK"}  # fmt: skip
    assert {(spec.name, signed) for spec in MESSAGES.values() for signed in (False, True)} <= ok
    reasons = {f["expect"] for v in VECTORS["vectors"] for f in v["frames"]}
    assert {r.name for r in Reject} <= reasons


def test_committed_vectors_match_the_definitions():
    assert gen_vectors.build() == VECTORS, "run: python -m firmware_protocol.gen_vectors"
    assert VECTORS["schema_hash"] == schema.SCHEMA_HASH.hex()


def test_committed_c_files_match_the_generator():
    for path, text in gen_c.expected_files().items():
        assert path.read_text() == text, (
            f"{path.name} is stale: run python -m firmware_protocol.gen_c"
        )


def test_a_changed_definition_changes_the_schema_seed(monkeypatch):
    before = schema.schema_text()
    spec = MESSAGES[0x03]
    swapped = (spec.fields[1], spec.fields[0], *spec.fields[2:])
    monkeypatch.setitem(schema.MESSAGES, 0x03, dataclasses.replace(spec, fields=swapped))
    assert schema.schema_text() != before
    monkeypatch.setitem(schema.MESSAGES, 0x03, spec)
    monkeypatch.setattr(schema, "ENUMS", schema.ENUMS[:-1])
    assert schema.schema_text() != before


def test_generators_check_mode_reports_fresh_files(capsys):
    assert gen_c.main(["--check"]) == 0
    assert gen_vectors.main(["--check"]) == 0


def test_every_stated_rate_agrees_with_the_timing_constants():
    """'Telemetry at 50 Hz' and the like, in FIRMWARE.md, the C header, the timing module and the
    message docstrings, must be 1000 / the period in firmware_protocol.timing."""
    import re

    from firmware_protocol import messages, timing

    rates = {
        "Telemetry": 1000 / timing.TELEMETRY_PERIOD_MS,
        "Setpoint": 1000 / timing.SETPOINT_PERIOD_MS,
        "Heartbeat": 1000 / timing.STATION_HEARTBEAT_PERIOD_MS,
    }
    assert timing.DEVICE_HEARTBEAT_PERIOD_MS == timing.STATION_HEARTBEAT_PERIOD_MS
    root = gen_vectors.VECTORS_PATH.parent
    texts = {
        path.name: path.read_text()
        for path in (root / "FIRMWARE.md", root / "c" / "rgblimp_protocol.h", root / "timing.py")
    }
    for word in rates:
        texts[f"{word} docstring"] = f"{word}: {getattr(messages, word).__doc__}"
    for word, rate in rates.items():
        stated = [
            (name, float(match.group(1)))
            for name, text in texts.items()
            for match in re.finditer(rf"\b{word}s?\b[^.\n|]{{0,40}}?\b(\d+) Hz", text)
        ]
        assert len(stated) >= 3, (word, stated)  # the docs, the header comment, the docstring
        assert all(value == rate for _, value in stated), (word, rate, stated)
