"""The NatNet frame-of-data parser against packets written from the documented layout.

The packets come from tests/natnet_packets.py (a writer that shares no code with the parser),
not from a live Motive.
"""

from __future__ import annotations

import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from station.mocap import natnet
from tests.natnet_packets import Body, FrameSpec, frame_packet, frame_payload, server_info_packet

VERSIONS = [(3, 0), (3, 1), (4, 0), (4, 1), (4, 2)]


def _busy_frame(frame_number: int = 4711) -> FrameSpec:
    """Every section populated; the wanted body (7) in the middle, body 8 lost by Motive."""
    return FrameSpec(
        frame_number=frame_number,
        bodies=[
            Body(3, (0.5, 1.0, -0.5)),
            Body(7, (1.25, 1.5, -2.0), (0.0, 0.38268343, 0.0, 0.92387953), 0.0004),
            Body(8, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), tracking_valid=False),
        ],
        timestamp_s=123.456,
        marker_sets=[("blimp", [(1.0, 1.5, -2.0)] * 4), ("all", [(0.1, 0.2, 0.3)] * 6)],
        unlabeled=[(9.0, 9.0, 9.0), (8.0, 8.0, 8.0)],
        skeletons=[(1, [Body(100), Body(101)])],
        labeled_markers=5,
        force_plates=[(1, [[1.0, 2.0, 3.0], [4.0]])],
        devices=[(2, [[0.5]])],
    )


@pytest.mark.parametrize("version", VERSIONS)
def test_round_trip_finds_the_wanted_body_among_the_others(version):
    message_id, payload = natnet.split_message(frame_packet(_busy_frame(), version))
    assert message_id == natnet.NAT_FRAMEOFDATA
    frame = natnet.parse_frame(payload, version)
    assert frame.frame_number == 4711
    assert frame.timestamp_s == pytest.approx(123.456)
    assert [b.body_id for b in frame.rigid_bodies] == [3, 7, 8]
    body = frame.body(7)
    assert body is not None and body.tracking_valid
    assert body.position_m == pytest.approx((1.25, 1.5, -2.0))
    assert body.quaternion_xyzw == pytest.approx((0.0, 0.38268343, 0.0, 0.92387953))
    assert body.mean_error_m == pytest.approx(0.0004)
    assert frame.body(8) is not None and not frame.body(8).tracking_valid
    assert frame.body(100) is None, "skeleton bones are not rigid bodies of the frame"


@pytest.mark.parametrize("version", VERSIONS)
def test_frame_without_end_of_data_tag_and_empty_sections(version):
    spec = FrameSpec(frame_number=1, bodies=[Body(2)], end_of_data_tag=False)
    frame = natnet.parse_frame(frame_payload(spec, version), version)
    assert [b.body_id for b in frame.rigid_bodies] == [2]


@pytest.mark.parametrize(
    ("written", "read"), [((3, 1), (4, 1)), ((4, 1), (3, 1)), ((4, 0), (4, 1))]
)
def test_a_frame_read_with_the_wrong_layout_is_rejected(written, read):
    """3.x and 4.1 layouts differ (byte counts, assets, precision time): the version matters."""
    with pytest.raises(natnet.NatNetError):
        natnet.parse_frame(frame_payload(_busy_frame(), written), read)


@pytest.mark.parametrize("version", [(2, 9), (5, 0)])
def test_unsupported_versions_are_refused(version):
    with pytest.raises(natnet.NatNetError, match="not supported"):
        natnet.parse_frame(frame_payload(_busy_frame(), (3, 1)), version)


@pytest.mark.parametrize("version", [(3, 1), (4, 1)])
def test_every_truncation_is_the_parsers_error(version):
    payload = frame_payload(_busy_frame(), version)
    for size in range(len(payload) - 4):  # dropping only the 4-byte end tag is legal
        with pytest.raises(natnet.NatNetError):
            natnet.parse_frame(payload[:size], version)


def test_header_size_must_match_the_datagram():
    packet = frame_packet(_busy_frame(), (3, 1))
    with pytest.raises(natnet.NatNetError, match="payload bytes"):
        natnet.split_message(packet[:-1])
    with pytest.raises(natnet.NatNetError, match="payload bytes"):
        natnet.split_message(packet + b"\0")
    with pytest.raises(natnet.NatNetError, match="header"):
        natnet.split_message(b"\x07")


@pytest.mark.parametrize("version", [(3, 1), (4, 1)])
def test_absurd_counts_are_rejected_before_use(version):
    payload = bytearray(frame_payload(_busy_frame(), version))
    # The marker-set count sits right after the frame number.
    for count in (-1, 2**31 - 1):
        payload[4:8] = struct.pack("<i", count)
        with pytest.raises(natnet.NatNetError, match="marker sets count"):
            natnet.parse_frame(bytes(payload), version)


def test_a_wrong_41_byte_count_is_caught():
    payload = bytearray(frame_payload(_busy_frame(), (4, 1)))
    size = struct.unpack_from("<i", payload, 8)[0]
    payload[8:12] = struct.pack("<i", size - 1)
    with pytest.raises(natnet.NatNetError):
        natnet.parse_frame(bytes(payload), (4, 1))


@settings(max_examples=300, deadline=None)
@given(
    version=st.sampled_from([(3, 1), (4, 1)]),
    edits=st.lists(st.tuples(st.integers(0, 10_000), st.integers(0, 255)), min_size=1, max_size=8),
    cut=st.integers(0, 10_000),
)
def test_mutated_frames_raise_only_the_parsers_error(version, edits, cut):
    payload = bytearray(frame_payload(_busy_frame(), version))
    for position, value in edits:
        payload[position % len(payload)] = value
    payload = payload[: max(1, len(payload) - cut % 64)]
    try:
        frame = natnet.parse_frame(bytes(payload), version)
    except natnet.NatNetError:
        return
    assert isinstance(frame, natnet.Frame)


@settings(max_examples=200, deadline=None)
@given(data=st.binary(max_size=600))
def test_random_datagrams_raise_only_the_parsers_error(data):
    try:
        message_id, payload = natnet.split_message(data)
        natnet.parse_frame(payload, (4, 1))
        natnet.parse_server_info(payload)
    except natnet.NatNetError:
        pass


def test_server_info_gives_the_stream_version():
    message_id, payload = natnet.split_message(server_info_packet((4, 1, 0, 0), name="Motive"))
    assert message_id == natnet.NAT_SERVERINFO
    info = natnet.parse_server_info(payload)
    assert info.application == "Motive"
    assert info.natnet_version == (4, 1, 0, 0)
    with pytest.raises(natnet.NatNetError):
        natnet.parse_server_info(payload[:260])


def test_requests_are_well_formed_messages():
    message_id, payload = natnet.split_message(natnet.connect_request())
    assert message_id == natnet.NAT_CONNECT and payload[:4] == b"Ping"
    assert natnet.split_message(natnet.keepalive_request())[0] == natnet.NAT_KEEPALIVE
