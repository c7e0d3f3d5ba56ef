"""Generate `golden_vectors.json`: frames as hex with their decoded fields, and invalid frames.

`python -m firmware_protocol.gen_vectors` writes the file; `--check` exits 1 when the committed
file differs from what the current definitions produce. Each vector is a short sequence of frames
fed, in order, to a fresh decoder (with the test key when `receiver_has_key`, bound to the session
of boot `receiver_boot_id` unless the vector says `"receiver_bound": false`; its own sender id is
`receiver_id` and it keeps the replay state of at most `receiver_max_peers` senders), each with
the expected outcome: "OK" with header and fields, or the Reject name. Signed frames of bound
messages carry the session key of that boot (firmware_protocol/session.py). The key is for tests
only.
"""

from __future__ import annotations

import argparse
import hmac
import json
import struct
import sys
import zlib
from pathlib import Path
from typing import Any

from firmware_protocol import schema
from firmware_protocol.codec import DEVICE_MAX_PEERS, encode_frame
from firmware_protocol.messages import (
    MESSAGES,
    Abort,
    Ack,
    Arm,
    Capability,
    DeviceState,
    Disarm,
    Heartbeat,
    Hello,
    Identity,
    Nack,
    NackReason,
    Reject,
    Release,
    ResetAbort,
    Setpoint,
    Telemetry,
    WatchdogState,
    pack_version,
    spec_of,
)
from firmware_protocol.session import session_key

VECTORS_PATH = Path(__file__).resolve().parent / "golden_vectors.json"
TEST_KEY = bytes(range(32))  # published in the file: never use it on a vehicle
OTHER_KEY = bytes(range(32, 64))
STATION_ID = 1
DEVICE_ID = 42
RECEIVER_ID = 200  # the sender id of the decoder every vector is fed to
RECEIVER_MAX_PEERS = DEVICE_MAX_PEERS  # the C codec's default RGB_MAX_PEERS
TEST_BOOT_ID = 0x5EED1234  # the boot whose session the keyed receiver speaks (as in Identity)
OTHER_BOOT_ID = 0x0BAD0B07  # a boot before a reboot: its frames must not verify

SAMPLES: tuple[Any, ...] = (
    Hello(nonce=0xC0FFEE01),
    Heartbeat(echo_sequence=77, echo_timestamp_us=1_700_000_000_123_456, echo_delay_us=850),
    Setpoint(thrust_gf=10.5, delta_x_mm=-12.25, delta_y_mm=0.1, valid_for_ms=250),
    Arm(),
    Disarm(),
    Release(),
    Abort(),
    ResetAbort(),
    Identity(
        device_id=0x0001B1E5,
        firmware_version=pack_version(0, 3, 1),
        protocol_version=schema.PROTOCOL_VERSION,
        capabilities=int(
            Capability.MOVING_MASS_X
            | Capability.MOVING_MASS_Y
            | Capability.SINGLE_THRUSTER
            | Capability.RELEASER
            | Capability.IMU
            | Capability.BATTERY_MONITOR
            | Capability.SIGNING
        ),
        boot_id=0x5EED1234,
        hello_nonce=0xC0FFEE01,
    ),
    Telemetry(
        state=DeviceState.RELEASED,
        watchdog=WatchdogState.OK,
        thrust_gf=9.75,
        delta_x_mm=15.0,
        delta_y_mm=-30.5,
        battery_v=3.81,
        roll_rad=0.125,
        pitch_rad=-0.0625,
        yaw_rad=3.14159265,
        p_radps=0.01,
        q_radps=-0.02,
        r_radps=0.3,
        last_setpoint_seq=4_000_000_000,
        setpoint_age_ms=18,
        heartbeat_age_ms=64,
        rejected_counts=tuple(range(0, 3 * len(Reject), 3)),
    ),
    Ack(command_msg_id=spec_of(Arm).msg_id, command_seq=1234),
    Nack(command_msg_id=spec_of(Release).msg_id, command_seq=1235, reason=NackReason.NOT_ARMED),
)
DEVICE_MESSAGES = {"Identity", "Telemetry", "Ack", "Nack"}


def raw_frame(
    msg_id: int,
    payload: bytes,
    *,
    sender_id: int = STATION_ID,
    sequence: int = 1,
    timestamp_us: int = 1_000,
    flags: int | None = None,
    key: bytes | None = None,
    seed: int = schema.CRC_SEED,
    version: int = schema.PROTOCOL_VERSION,
    magic: bytes = schema.MAGIC,
    payload_len: int | None = None,
) -> bytes:
    """A frame built field by field, to make frames the encoder would refuse to make."""
    if flags is None:
        flags = schema.FLAG_SIGNED if key is not None else 0
    length = len(payload) if payload_len is None else payload_len
    head = schema.HEADER.pack(
        magic, version, flags, msg_id, sender_id, length, sequence, timestamp_us
    )
    body = head + payload
    body += struct.pack("<I", zlib.crc32(body, seed))
    if key is not None:
        body += hmac.digest(key, body, "sha256")[: schema.TAG_BYTES]
    return body


def field_values(message: Any) -> dict[str, Any]:
    """JSON-ready field values (enums as their integers, arrays as lists)."""
    values = {}
    for f in spec_of(message).fields:
        value = getattr(message, f.name)
        values[f.name] = list(value) if f.count != 1 else (
            int(value) if f.code != "f" else float(value)
        )  # fmt: skip
    return values


def _ok(frame: bytes, message: Any) -> dict[str, Any]:
    header = dict(zip(schema.HEADER_FIELDS, schema.HEADER.unpack_from(frame), strict=True))
    del header["magic"]
    # what the receiver gets: float32-rounded values
    decoded = spec_of(message).unpack(spec_of(message).pack(message))
    return {
        "hex": frame.hex(),
        "expect": "OK",
        "message": spec_of(message).name,
        "header": header,
        "fields": field_values(decoded),
    }


def _bad(frame: bytes, reason: Reject) -> dict[str, Any]:
    return {"hex": frame.hex(), "expect": reason.name}


def _vector(
    name: str, receiver_has_key: bool, frames: list[dict[str, Any]], why: str, bound: bool = True
) -> dict:
    vector = {"name": name, "why": why, "receiver_has_key": receiver_has_key, "frames": frames}
    if not bound:
        vector["receiver_bound"] = False
    return vector


def _encode(
    message: Any,
    sequence: int,
    timestamp_us: int,
    key: bytes | None,
    sender: int = 0,
    boot_id: int = TEST_BOOT_ID,
):
    sender = sender or (DEVICE_ID if spec_of(message).name in DEVICE_MESSAGES else STATION_ID)
    return encode_frame(
        message, sender_id=sender, sequence=sequence, timestamp_us=timestamp_us, key=key,
        boot_id=boot_id,
    )  # fmt: skip


def valid_vectors() -> list[dict]:
    vectors = []
    for index, message in enumerate(SAMPLES):
        for key in (None, TEST_KEY):
            sequence = 1000 + 2 * index + (key is not None)
            frame = _encode(message, sequence, 1_700_000_000_000_000 + sequence, key)
            kind = "signed" if key else "unsigned"
            name = f"{spec_of(message).name}_{kind}"
            vectors.append(_vector(name, key is not None, [_ok(frame, message)], f"{kind} frame"))
    return vectors


def invalid_vectors() -> list[dict]:
    k = TEST_KEY
    arm = _encode(Arm(), 5, 500, None)
    setpoint = SAMPLES[2]
    sp_payload = spec_of(setpoint).pack(setpoint)
    signed = _encode(setpoint, 6, 600, k)
    flipped_tag = signed[:-1] + bytes([signed[-1] ^ 0x01])
    crc_bad = bytearray(_encode(setpoint, 6, 600, None))
    crc_bad[20] ^= 0x10
    nack = SAMPLES[-1]
    bad_enum = spec_of(nack).pack(nack)[:-1] + b"\xee"
    nan_payload = struct.pack("<f", float("nan")) + sp_payload[4:]
    frames_at = [_encode(Arm(), seq, ts, None) for seq, ts in ((10, 1000), (9, 1001), (11, 999))]
    wrap = [_encode(Heartbeat(), seq, 2000 + i, None) for i, seq in enumerate((2**32 - 1, 0))]
    far = _encode(Arm(), 5 + 2**31, 3000, None)
    first = _encode(Arm(), 5, 2000, None)
    other_sender = _encode(Arm(), 1, 10, None, sender=7)
    reflected = _encode(Arm(), 1, 10, k, sender=RECEIVER_ID)
    first_signed = _encode(Arm(), 2, 20, k, sender=STATION_ID)
    crowd = [_encode(Arm(), 1, 10, None, sender=10 + i) for i in range(RECEIVER_MAX_PEERS + 1)]
    session = session_key(k, TEST_BOOT_ID)
    hello = _encode(SAMPLES[0], 3, 30, k)
    earlier_boot = _encode(Arm(), 4, 40, k, boot_id=OTHER_BOOT_ID)
    vehicle_keyed_arm = raw_frame(0x10, b"", sequence=4, timestamp_us=40, key=k)
    return [
        _vector("too_short", False, [_bad(b"RG\x01\x00", Reject.TOO_SHORT)], "below 23 bytes"),
        _vector(
            "too_long",
            False,
            [_bad(signed + bytes(schema.MAX_FRAME_BYTES), Reject.TOO_LONG)],
            "above MAX_FRAME_BYTES",
        ),  # fmt: skip
        _vector("bad_magic", False, [_bad(b"XY" + arm[2:], Reject.BAD_MAGIC)], "not 'RG'"),
        _vector(
            "bad_version",
            False,
            [_bad(raw_frame(0x10, b"", version=1), Reject.BAD_VERSION)],
            "version 1 (before boot-bound sessions)",
        ),  # fmt: skip
        _vector(
            "bad_flags",
            False,
            [_bad(raw_frame(0x10, b"", flags=0x04), Reject.BAD_FLAGS)],
            "reserved flag bit",
        ),  # fmt: skip
        _vector(
            "payload_len_over_max",
            False,
            [_bad(raw_frame(0x21, bytes(60), payload_len=200), Reject.TOO_LONG)],
            "payload_len above 128",
        ),  # fmt: skip
        _vector("truncated", True, [_bad(signed[:-1], Reject.LENGTH_MISMATCH)], "one byte missing"),
        _vector(
            "payload_size_for_message",
            False,
            [_bad(raw_frame(0x10, b"\x00"), Reject.LENGTH_MISMATCH)],
            "Arm with a 1-byte payload",
        ),  # fmt: skip
        _vector("crc_mismatch", False, [_bad(bytes(crc_bad), Reject.CRC_MISMATCH)], "bit flip"),
        _vector(
            "schema_mismatch",
            False,
            [_bad(raw_frame(0x03, sp_payload, seed=schema.CRC_SEED ^ 0x1), Reject.CRC_MISMATCH)],
            "a peer with other message definitions (different CRC seed)",
        ),  # fmt: skip
        _vector(
            "unknown_message",
            False,
            [_bad(raw_frame(0x7F, b"\x01\x02"), Reject.UNKNOWN_MESSAGE)],
            "id 0x7f with a valid CRC",
        ),  # fmt: skip
        _vector("unsigned_refused", True, [_bad(arm, Reject.UNSIGNED)], "key configured"),
        _vector("bad_tag", True, [_bad(flipped_tag, Reject.BAD_TAG)], "tag bit flip"),
        _vector(
            "wrong_key",
            True,
            [_bad(_encode(setpoint, 6, 600, OTHER_KEY), Reject.BAD_TAG)],
            "signed with another vehicle's key",
        ),  # fmt: skip
        _vector("signed_without_key", False, [_bad(signed, Reject.BAD_TAG)], "cannot verify"),
        _vector(
            "bad_enum",
            False,
            [_bad(raw_frame(0x23, bad_enum, sender_id=DEVICE_ID), Reject.BAD_PAYLOAD)],
            "Nack reason 0xee",
        ),  # fmt: skip
        _vector(
            "nan_float",
            True,
            [_bad(raw_frame(0x03, nan_payload, key=session), Reject.BAD_PAYLOAD)],
            "signed Setpoint with thrust NaN",
        ),  # fmt: skip
        _vector(
            "replay_duplicate",
            False,
            [_ok(arm, Arm()), _bad(arm, Reject.REPLAY)],
            "same frame twice",
        ),  # fmt: skip
        _vector(
            "replay_older_sequence",
            False,
            [_ok(frames_at[0], Arm()), _bad(frames_at[1], Reject.REPLAY)],
            "sequence 10 then 9",
        ),  # fmt: skip
        _vector(
            "replay_timestamp_backwards",
            False,
            [_ok(frames_at[0], Arm()), _bad(frames_at[2], Reject.REPLAY)],
            "sequence 11 but timestamp 999 < 1000",
        ),  # fmt: skip
        _vector(
            "sequence_wrap",
            False,
            [_ok(wrap[0], Heartbeat()), _ok(wrap[1], Heartbeat()), _bad(wrap[0], Reject.REPLAY)],
            "2**32-1 then 0 is newer; 2**32-1 again is not",
        ),  # fmt: skip
        _vector(
            "replay_half_window",
            False,
            [_ok(first, Arm()), _bad(far, Reject.REPLAY)],
            "2**31 ahead counts as behind",
        ),  # fmt: skip
        _vector(
            "per_sender_state",
            False,
            [_ok(first, Arm()), _ok(other_sender, Arm())],
            "another sender starts its own window",
        ),  # fmt: skip
        _vector(
            "reflected_own_sender_id",
            True,
            [_bad(reflected, Reject.REFLECTED), _ok(first_signed, Arm())],
            f"a signed frame carrying the receiver's own id {RECEIVER_ID} (our frame echoed "
            "back); refused, and another sender is still accepted",
        ),  # fmt: skip
        _vector(
            "session_of_an_earlier_boot",
            True,
            [_bad(earlier_boot, Reject.BAD_TAG), _ok(first_signed, Arm())],
            f"an Arm recorded during boot {OTHER_BOOT_ID:#010x}, replayed after a reboot into "
            f"boot {TEST_BOOT_ID:#010x}: its session key is another, so its tag fails",
        ),  # fmt: skip
        _vector(
            "bound_message_signed_with_the_vehicle_key",
            True,
            [_bad(vehicle_keyed_arm, Reject.BAD_TAG)],
            "only Hello and Identity are signed with the vehicle key itself",
        ),  # fmt: skip
        _vector(
            "no_session_yet",
            True,
            [_ok(hello, SAMPLES[0]), _bad(first_signed, Reject.BAD_TAG)],
            "a receiver not bound to a boot yet accepts Hello (and Identity) and nothing else",
            bound=False,
        ),  # fmt: skip
        _vector(
            "too_many_senders",
            False,
            [_ok(f, Arm()) for f in crowd[:-1]]
            + [_bad(crowd[-1], Reject.TOO_MANY_SENDERS), _bad(crowd[0], Reject.REPLAY)],
            f"{RECEIVER_MAX_PEERS} senders fill the replay table; a new one is refused, and no "
            "known sender was forgotten (its old frame is still a replay)",
        ),  # fmt: skip
    ]


def build() -> dict[str, Any]:
    return {
        "about": "RGBlimp protocol golden vectors; generated by python -m "
        "firmware_protocol.gen_vectors. Feed each vector's frames in order to a fresh decoder.",
        "protocol_version": schema.PROTOCOL_VERSION,
        "schema_hash": schema.SCHEMA_HASH.hex(),
        "crc_seed": schema.CRC_SEED,
        "max_frame_bytes": schema.MAX_FRAME_BYTES,
        "test_key_hex": TEST_KEY.hex(),
        "receiver_id": RECEIVER_ID,
        "receiver_max_peers": RECEIVER_MAX_PEERS,
        "receiver_boot_id": TEST_BOOT_ID,
        "messages": {
            spec.name: {"id": spec.msg_id, "size": spec.size} for spec in MESSAGES.values()
        },
        "vectors": valid_vectors() + invalid_vectors(),
    }


def render() -> str:
    return json.dumps(build(), indent=1) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m firmware_protocol.gen_vectors")
    parser.add_argument("--check", action="store_true", help="exit 1 if the file is stale")
    args = parser.parse_args(argv)
    text = render()
    current = VECTORS_PATH.read_text() if VECTORS_PATH.exists() else ""
    if args.check:
        if current != text:
            print("golden_vectors.json is stale: run python -m firmware_protocol.gen_vectors")
            return 1
        return 0
    VECTORS_PATH.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
