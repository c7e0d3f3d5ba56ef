"""The station's NatNet mocap source on real UDP sockets on 127.0.0.1, against a fake Motive.

The fake (tests/integration/natnet_fake_motive.py) streams 120 Hz frames built from the
documented NatNet layout, not captured from a live Motive.
"""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest

from station.common.errors import UserError
from station.mocap.adapter import MocapInput
from station.mocap.natnet_source import NatNetStream
from station.runtime.pose_sources import PoseSources
from tests.integration import natnet_fake_motive as fake
from tests.integration.natnet_fake_motive import FakeMotive
from tests.natnet_packets import Body, FrameSpec, frame_packet

DEADLINE_S = 20.0
"""Upper bound for a stream of ~1.3 s to arrive, for loaded machines; never a speed check."""


def _collect(stream: NatNetStream, motive: FakeMotive, want: int) -> list:
    samples = []
    deadline = time.monotonic() + DEADLINE_S
    while len(samples) < want and time.monotonic() < deadline:
        sample = stream.read(timeout=0.2)
        if sample is not None:
            samples.append(sample)
    return samples


def _check_poses(samples: list) -> None:
    """Every sample is its frame's pose in NED; frame numbers and Motive timestamps carried."""
    into = MocapInput()
    for sample in samples:
        k = sample.frame_number
        pose = into.push(sample)
        assert pose == pytest.approx(fake.expected_ned(k), abs=2e-6), f"frame {k}"
        assert sample.capture_time_s == pytest.approx(k / fake.RATE_HZ)
    lost = len(fake.LOST_FRAMES) + 1  # the untracked frames and the one never sent
    assert into.frames_missed == lost


EXPECTED_FRAMES = [k for k in range(150) if k not in fake.LOST_FRAMES and k != fake.DROPPED_FRAME]


@pytest.mark.parametrize("version", [(3, 1), (4, 1)])
def test_unicast_stream_gives_the_ned_pose_with_version_from_server_info(version):
    motive = FakeMotive(version)
    motive.start()
    uri = f"natnet://127.0.0.1:{motive.command_port}?rigid_body=2&mode=unicast&local=127.0.0.1"
    try:
        with NatNetStream(uri) as stream:
            assert stream.version == version
            assert stream.server_info is not None and stream.server_info.application == "Motive"
            samples = _collect(stream, motive, len(EXPECTED_FRAMES))
            deadline = time.monotonic() + DEADLINE_S
            while motive.keepalives == 0 and time.monotonic() < deadline:
                stream.read(timeout=0.1)  # the stream ran > 1 s: a keepalive is due
            assert [s.frame_number for s in samples] == EXPECTED_FRAMES
            _check_poses(samples)
            assert stream.untracked == len(fake.LOST_FRAMES)
            assert stream.malformed == 1
            assert motive.keepalives >= 1 and motive.connects == 1
    finally:
        motive.close()


def test_pose_sources_open_natnet_by_scheme_and_count_what_they_drop():
    motive = FakeMotive((3, 0))
    motive.start()
    records = []
    uri = (
        f"natnet://127.0.0.1:{motive.command_port}?rigid_body=2&mode=unicast&local=127.0.0.1"
        "&version=3.0"
    )
    sources = PoseSources(uri, None, lambda topic, record: records.append((topic, record)))
    try:
        deadline = time.monotonic() + DEADLINE_S
        poses = []
        while sources.frames < len(EXPECTED_FRAMES) and time.monotonic() < deadline:
            pose = sources.read_mocap(0.0)
            if pose is not None:
                poses.append(pose)
            time.sleep(0.025)  # the station's 40 Hz tick: several frames wait per read
        assert sources.frames == len(EXPECTED_FRAMES)
        assert sources.mocap_rate_hz == 120.0
        last = records[-1][1]
        assert records[-1][0] == "/mocap" and last["frame_number"] == 149
        assert np.asarray(last["pose_ned"]) == pytest.approx(fake.expected_ned(149), abs=2e-6)
        assert poses[-1] == pytest.approx(fake.expected_ned(149), abs=2e-6)
        counters = sources.counters()
        assert counters["mocap untracked"] == len(fake.LOST_FRAMES)
        assert counters["mocap malformed"] == 1
        assert counters["mocap missed"] == len(fake.LOST_FRAMES) + 1
    finally:
        sources.close()
        motive.close()


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_multicast_listener_needs_no_command_channel_with_version_given():
    group, port = "239.255.42.99", _free_udp_port()
    uri = f"natnet://127.0.0.1?rigid_body=2&multicast={group}&data_port={port}&local=127.0.0.1"
    try:
        stream = NatNetStream(uri + "&version=4.1")
    except UserError as exc:  # no multicast on this host's loopback
        pytest.skip(f"multicast on 127.0.0.1 unavailable: {exc}")
    motive = FakeMotive((4, 1), multicast=(group, port))
    try:
        motive.start()
        samples = _collect(stream, motive, len(EXPECTED_FRAMES))
        if not samples and motive.sent:
            pytest.skip("multicast datagrams do not loop back on this host")
        assert [s.frame_number for s in samples] == EXPECTED_FRAMES
        _check_poses(samples)
        assert motive.connects == 0, "a listener given version= sends nothing"
    finally:
        stream.close()
        motive.close()


def test_no_server_info_is_a_clear_error_naming_version():
    silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    silent.bind(("127.0.0.1", 0))
    try:
        port = silent.getsockname()[1]
        uri = f"natnet://127.0.0.1:{port}?rigid_body=2&mode=unicast&local=127.0.0.1&timeout=0.3"
        with pytest.raises(UserError, match="no NAT_SERVERINFO.*version=X.Y"):
            NatNetStream(uri)
    finally:
        silent.close()


def test_a_server_streaming_an_unsupported_version_is_refused():
    motive = FakeMotive((4, 1), natnet_version_reply=(2, 9, 0, 0))
    motive.start()
    uri = f"natnet://127.0.0.1:{motive.command_port}?rigid_body=2&mode=unicast&local=127.0.0.1"
    try:
        with pytest.raises(UserError, match="2.9 is not supported"):
            NatNetStream(uri)
    finally:
        motive.close()


def test_bad_datagrams_are_counted_and_the_stream_goes_on():
    """Truncated, garbage and NaN frames count as malformed, a missing body as untracked."""
    server = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    server.bind(("127.0.0.1", 0))
    server.settimeout(5.0)
    uri = (
        f"natnet://127.0.0.1:{server.getsockname()[1]}?rigid_body=2&mode=unicast"
        "&local=127.0.0.1&version=4.1"
    )
    try:
        with NatNetStream(uri) as stream:
            _, client = server.recvfrom(65535)  # the NAT_CONNECT tells where to stream
            version = (4, 1)
            good = frame_packet(FrameSpec(7, [Body(1), Body(2, (1.0, 2.0, 3.0))]), version)
            nan = frame_packet(FrameSpec(8, [Body(2, (float("nan"), 0.0, 0.0))]), version)
            absent = frame_packet(FrameSpec(9, [Body(1)]), version)
            other = bytes((8, 0, 3, 0)) + b"hi\0"  # NAT_MESSAGESTRING: not a frame, ignored
            for data in (good[:-9], b"\xff" * 3, nan, absent, other, good):
                server.sendto(data, client)
            deadline = time.monotonic() + DEADLINE_S
            sample = None
            while sample is None and time.monotonic() < deadline:
                sample = stream.read(timeout=0.2)
            assert sample is not None and sample.frame_number == 7
            assert sample.position_zup_m == pytest.approx((1.0, -3.0, 2.0))
            assert (stream.malformed, stream.untracked) == (3, 1)
    finally:
        server.close()
