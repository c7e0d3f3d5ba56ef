"""The codec's checks, one behaviour each: framing, CRC schema seed, signing, replay window."""

from __future__ import annotations

import struct
import zlib

import pytest

from firmware_protocol import schema
from firmware_protocol.codec import (
    MAX_FRAME_BYTES,
    Codec,
    DecodeError,
    EncodeError,
    ReplayError,
    decode_frame,
    encode_frame,
    station_first_sequence,
)
from firmware_protocol.fastpath import Signer
from firmware_protocol.messages import (
    Arm,
    DeviceState,
    Hello,
    Identity,
    Nack,
    NackReason,
    Reject,
    Setpoint,
    Telemetry,
)
from firmware_protocol.session import session_key

KEY = bytes(range(32))
BOOT = 0x5EED1234  # the device boot whose session these codecs speak
OTHER_KEY = bytes(range(1, 33))
SETPOINT = Setpoint(thrust_gf=10.0, delta_x_mm=1.5, delta_y_mm=-2.0, valid_for_ms=250)


def _reason(data: bytes, codec: Codec | None = None) -> Reject:
    codec = codec or Codec(9)
    with pytest.raises(DecodeError) as caught:
        codec.decode(data)
    assert str(caught.value)  # a sentence for a person, never empty
    return caught.value.reason


def _reseal(frame: bytes, *, seed: int = schema.CRC_SEED) -> bytes:
    """An unsigned frame with its CRC recomputed after an edit (to reach checks behind the CRC)."""
    end = len(frame) - schema.CRC_BYTES
    return frame[:end] + struct.pack("<I", zlib.crc32(frame[:end], seed))


def test_round_trip_unsigned_and_signed():
    for key in (None, KEY):
        tx, rx = Codec(1, key, boot_id=BOOT), Codec(2, key, boot_id=BOOT)
        frame = rx.decode(tx.encode(SETPOINT, timestamp_us=123))
        assert frame.message == SETPOINT
        assert frame.header.sender_id == 1
        assert frame.header.timestamp_us == 123
        assert frame.header.signed is (key is not None)


def test_sizes_are_stated_and_enforced():
    assert len(encode_frame(Arm(), sender_id=1, sequence=0, timestamp_us=0)) == 23
    signed = encode_frame(SETPOINT, sender_id=1, sequence=0, timestamp_us=0, key=KEY, boot_id=BOOT)
    assert len(signed) == 19 + 14 + 4 + 16
    assert MAX_FRAME_BYTES == 19 + 128 + 4 + 16
    assert _reason(b"RG\x01") is Reject.TOO_SHORT
    assert _reason(signed + bytes(MAX_FRAME_BYTES)) is Reject.TOO_LONG


def test_header_checks():
    frame = encode_frame(Arm(), sender_id=1, sequence=0, timestamp_us=0)
    assert _reason(b"XX" + frame[2:]) is Reject.BAD_MAGIC
    assert _reason(frame[:2] + b"\x01" + frame[3:]) is Reject.BAD_VERSION  # before sessions
    assert _reason(frame[:3] + b"\x80" + frame[4:]) is Reject.BAD_FLAGS
    assert _reason(frame + b"\x00") is Reject.LENGTH_MISMATCH
    assert _reason(frame[:-1] + bytes([frame[-1] ^ 1])) is Reject.CRC_MISMATCH
    unknown = _reseal(frame[:4] + b"\x7f" + frame[5:])
    assert _reason(unknown) is Reject.UNKNOWN_MESSAGE


def test_payload_size_must_match_the_message():
    frame = encode_frame(Arm(), sender_id=1, sequence=0, timestamp_us=0)
    longer = frame[:6] + b"\x01" + frame[7:-4] + b"\x00" + b"\x00" * 4
    assert _reason(_reseal(longer)) is Reject.LENGTH_MISMATCH


def test_peer_with_other_definitions_fails_the_crc():
    frame = encode_frame(SETPOINT, sender_id=1, sequence=0, timestamp_us=0)
    assert _reason(_reseal(frame, seed=schema.CRC_SEED ^ 1)) is Reject.CRC_MISMATCH
    assert decode_frame(_reseal(frame)).message == SETPOINT  # same definitions: accepted


def test_signing():
    signed = Codec(1, KEY, boot_id=BOOT).encode(SETPOINT, timestamp_us=1)
    unsigned = Codec(1).encode(SETPOINT, timestamp_us=1)
    assert _reason(unsigned, Codec(2, KEY, boot_id=BOOT)) is Reject.UNSIGNED
    assert _reason(signed, Codec(2, OTHER_KEY, boot_id=BOOT)) is Reject.BAD_TAG
    assert (
        _reason(signed[:-1] + bytes([signed[-1] ^ 1]), Codec(2, KEY, boot_id=BOOT))
        is Reject.BAD_TAG
    )
    assert _reason(signed, Codec(2)) is Reject.BAD_TAG  # signed, but nothing to check it with
    # a forged payload with a correct CRC still fails the tag
    forged = bytearray(signed)
    forged[19] ^= 0x40
    body = bytes(forged[: 19 + 14])
    forged[33:37] = struct.pack("<I", zlib.crc32(body, schema.CRC_SEED))
    assert _reason(bytes(forged), Codec(2, KEY, boot_id=BOOT)) is Reject.BAD_TAG


def test_bad_payload_values_are_refused():
    nack = encode_frame(
        Nack(command_msg_id=0x10, command_seq=4, reason=NackReason.NOT_ARMED),
        sender_id=1,
        sequence=0,
        timestamp_us=0,
    )
    bad_enum = nack[: 19 + 5] + b"\xee" + nack[19 + 6 :]
    assert _reason(_reseal(bad_enum)) is Reject.BAD_PAYLOAD
    setpoint = encode_frame(SETPOINT, sender_id=1, sequence=0, timestamp_us=0)
    nan = setpoint[:19] + struct.pack("<f", float("nan")) + setpoint[23:]
    assert _reason(_reseal(nan)) is Reject.BAD_PAYLOAD


def test_replay_window():
    tx, rx = Codec(1), Codec(2)
    first, second = (tx.encode(Arm(), timestamp_us=t) for t in (10, 20))
    rx.decode(first)
    rx.decode(second)
    assert _reason(second, rx) is Reject.REPLAY  # duplicate
    assert _reason(first, rx) is Reject.REPLAY  # older
    newer_seq_older_time = tx.encode(Arm(), timestamp_us=5)
    assert _reason(newer_seq_older_time, rx) is Reject.REPLAY
    same_time = tx.encode(Arm(), timestamp_us=20)  # two frames in one microsecond are fine
    assert rx.decode(same_time).header.sequence == 3
    other_sender = Codec(7).encode(Arm(), timestamp_us=0)  # state is per sender
    assert rx.decode(other_sender).header.sender_id == 7


def test_a_frame_with_our_own_sender_id_is_refused_as_reflected():
    station = Codec(1, KEY, boot_id=BOOT)
    echoed = station.encode(Arm(), timestamp_us=10)  # authentic: signed with the link's key
    assert _reason(echoed, station) is Reject.REFLECTED
    assert station.last_accepted(1) is None  # no replay state was taken from it
    assert Codec(2, KEY, boot_id=BOOT).decode(echoed).header.sender_id == 1  # the peer accepts it


def test_a_full_sender_table_refuses_new_senders_and_forgets_none():
    device = Codec(42, max_peers=2)
    a, b, c = (Codec(sender) for sender in (1, 2, 3))
    recorded = a.encode(Arm(), timestamp_us=1)
    device.decode(recorded)
    device.decode(b.encode(Arm(), timestamp_us=1))
    assert _reason(c.encode(Arm(), timestamp_us=1), device) is Reject.TOO_MANY_SENDERS
    assert _reason(recorded, device) is Reject.REPLAY  # sender 1 was not forgotten
    assert device.last_accepted(3) is None
    device.reset_peer(2)  # a place is freed only on purpose
    assert device.decode(c.encode(Arm(), timestamp_us=2)).header.sender_id == 3
    assert Codec(42).max_peers is None  # unbounded by default: 256 ids at most
    with pytest.raises(ValueError, match="max_peers"):
        Codec(42, max_peers=0)


def test_sequence_wraps_at_32_bits():
    tx, rx = Codec(1, first_sequence=2**32 - 2), Codec(2)
    sequences = [rx.decode(tx.encode(Arm(), timestamp_us=t)).header.sequence for t in range(4)]
    assert sequences == [2**32 - 2, 2**32 - 1, 0, 1]
    half_way_back = encode_frame(Arm(), sender_id=1, sequence=2**31 + 1, timestamp_us=9)
    assert _reason(half_way_back, rx) is Reject.REPLAY


def test_rebooted_device_is_accepted_when_its_identity_answers_our_hello():
    station, device = Codec(1, KEY, boot_id=BOOT), Codec(20, KEY, boot_id=BOOT)
    old_telemetry = [device.encode(Telemetry(**_telemetry()), timestamp_us=1000 + t)
                     for t in range(3)]  # fmt: skip
    for frame in old_telemetry[:2]:
        station.decode(frame)
    rebooted = Codec(20, KEY, boot_id=77)  # sequence from 0, a new boot id: a new session

    def identity(nonce: int) -> bytes:
        message = Identity(device_id=5, firmware_version=1, protocol_version=1, capabilities=0,
                           boot_id=77, hello_nonce=nonce)  # fmt: skip
        return rebooted.encode(message, timestamp_us=3)

    with pytest.raises(ReplayError) as stale:
        station.decode(identity(0xAAAA))  # an old recording answering another Hello
    assert station.accept_reboot(stale.value, hello_nonce=0xABCD) is None
    with pytest.raises(ReplayError) as fresh:
        station.decode(identity(0xABCD))
    assert station.accept_reboot(fresh.value, hello_nonce=0xABCD).message.boot_id == 77
    after = rebooted.encode(Telemetry(**_telemetry()), timestamp_us=4)
    assert _reason(after, station) is Reject.BAD_TAG  # the new boot's session: not bound yet
    station.bind(77)
    assert station.decode(after).header.sequence == 2  # the window restarted from the Identity
    # What the device sent during its previous boot no longer verifies, fresh sequence or not.
    station.reset_peer(20)
    assert _reason(old_telemetry[2], station) is Reject.BAD_TAG
    station.reset_peer(20)
    assert station.last_accepted(20) is None


def test_station_first_sequence_stays_ahead_of_a_previous_run():
    first = station_first_sequence(1_765_000_000.0)
    sent_in_ten_minutes = 600 * 50  # 50 frames/s
    assert station_first_sequence(1_765_000_600.0) - first > sent_in_ten_minutes


def test_encode_refuses_values_that_do_not_fit():
    with pytest.raises(EncodeError, match="valid_for_ms"):
        Codec(1).encode(Setpoint(1.0, 0.0, 0.0, valid_for_ms=70000), timestamp_us=0)
    with pytest.raises(EncodeError, match="thrust_gf"):
        Codec(1).encode(Setpoint(float("inf"), 0.0, 0.0, 1), timestamp_us=0)
    with pytest.raises(EncodeError, match="sender_id"):
        encode_frame(Hello(), sender_id=300, sequence=0, timestamp_us=0)
    with pytest.raises(ValueError, match="32 bytes"):
        Codec(1, b"short")


def test_telemetry_counts_rejections_by_reason():
    counts = tuple(range(1, len(Reject) + 1))
    telemetry = Telemetry(**_telemetry(rejected_counts=counts))
    assert telemetry.rejected(Reject.BAD_MAGIC) == 1
    assert telemetry.rejected_by_reason()[list(Reject)[-1].name] == len(Reject)
    frame = Codec(2).decode(Codec(1).encode(telemetry, timestamp_us=0))
    assert frame.message.rejected_counts == counts
    assert frame.message.state is DeviceState.ARMED


def _telemetry(**changes):
    values = dict(
        state=DeviceState.ARMED, watchdog=0, thrust_gf=10.0, delta_x_mm=0.5, delta_y_mm=-0.5,
        battery_v=3.75, roll_rad=0.0, pitch_rad=0.125, yaw_rad=-1.0, p_radps=0.0, q_radps=0.0,
        r_radps=0.25, last_setpoint_seq=17,
    )  # fmt: skip
    values.update(changes)
    return values


def test_a_session_key_is_the_same_from_the_key_and_from_its_pads():
    assert session_key(KEY, BOOT) == Signer(KEY).session_key(BOOT)
    assert session_key(KEY, BOOT) != session_key(KEY, BOOT + 1) != session_key(OTHER_KEY, BOOT)


def test_without_a_session_only_hello_and_identity_go_either_way():
    station, device = Codec(1, KEY), Codec(20, KEY, boot_id=BOOT)
    before = station.next_sequence
    with pytest.raises(EncodeError, match="no session yet"):
        station.encode(Arm(), timestamp_us=1)
    assert station.next_sequence == before  # the refused frame used up no sequence number
    assert device.decode(station.encode(Hello(nonce=3), timestamp_us=2)).message == Hello(3)
    telemetry = device.encode(Telemetry(**_telemetry()), timestamp_us=3)
    with pytest.raises(DecodeError, match="no session yet") as refused:
        station.decode(telemetry)
    assert refused.value.reason is Reject.BAD_TAG
    station.bind(BOOT)
    assert isinstance(station.decode(telemetry).message, Telemetry)
    assert device.decode(station.encode(Arm(), timestamp_us=4)).message == Arm()


def test_a_frame_recorded_before_a_reboot_fails_after_it_whatever_its_sequence():
    station = Codec(1, KEY, boot_id=BOOT)
    recorded = station.encode(Arm(), timestamp_us=10)
    rebooted = Codec(20, KEY, boot_id=BOOT + 1)  # an empty replay table, a new boot id
    assert _reason(recorded, rebooted) is Reject.BAD_TAG
    assert Codec(20, KEY, boot_id=BOOT).decode(recorded).message == Arm()  # its own boot: fine
