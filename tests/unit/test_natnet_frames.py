"""Motive's axes to the station's NED pose, on known rotations, and the natnet:// URI options."""

from __future__ import annotations

import itertools
import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from station.common.errors import UserError
from station.mocap.adapter import pose_ned_from_zup, rotation_from_quaternion
from station.mocap.natnet_source import motive_to_zup, parse_natnet_uri, zup_pose
from station.runtime.flight_state import DEFAULT_BANDS, readiness_reasons
from station.runtime.pose_sources import with_mocap_band


def _ned(up: str, forward: str, p, q) -> np.ndarray:
    position, quaternion = zup_pose(motive_to_zup(up, forward), p, q)
    return pose_ned_from_zup(position, quaternion)


def _about(axis: tuple[float, float, float], angle_rad: float) -> tuple[float, ...]:
    s = math.sin(angle_rad / 2)
    return (axis[0] * s, axis[1] * s, axis[2] * s, math.cos(angle_rad / 2))


@pytest.mark.parametrize("up", ["y", "z"])
def test_every_allowed_axis_choice_is_a_proper_rotation(up):
    for sign, axis in itertools.product("+-", "xyz"):
        if axis == up:
            with pytest.raises(ValueError):
                motive_to_zup(up, f"{sign}{axis}")
            continue
        m = motive_to_zup(up, f"{sign}{axis}")
        assert np.allclose(m @ m.T, np.eye(3)) and np.linalg.det(m) == pytest.approx(1.0)


def test_y_up_position_height_and_sides():
    # Motive y-up, x along the arena: z is the arena's right, y the height.
    pose = _ned("y", "x", (1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0))
    assert pose == pytest.approx([1.0, 3.0, -2.0, 0.0, 0.0, 0.0])


def test_y_up_turn_about_the_vertical_is_yaw_to_the_left():
    # +90° about Motive's up axis turns the nose from the arena's +x to its left: ψ = −90° in NED.
    pose = _ned("y", "x", (0.0, 1.0, 0.0), _about((0.0, 1.0, 0.0), math.pi / 2))
    assert pose[3:] == pytest.approx([0.0, 0.0, -math.pi / 2], abs=1e-12)


def test_y_up_nose_up_is_positive_pitch():
    # Nose up (+x turning towards +y, Motive's up) is +θ about Motive's +z (the arena's right);
    # NED pitch, nose up, is +θ.
    pose = _ned("y", "x", (0.0, 1.0, 0.0), _about((0.0, 0.0, 1.0), 0.3))
    assert pose[3:] == pytest.approx([0.0, 0.3, 0.0], abs=1e-12)


def test_y_up_with_minus_z_forward_right_wing_down_is_positive_roll():
    # forward = −z: Motive's +x is then the arena's right; rolling about the nose (−z) by +φ
    # puts the right wing down: positive NED roll.
    pose = _ned("y", "-z", (0.5, 1.0, -2.0), _about((0.0, 0.0, -1.0), 0.2))
    assert pose == pytest.approx([2.0, 0.5, -1.0, 0.2, 0.0, 0.0], abs=1e-6)


def test_z_up_with_x_forward_is_the_station_world_itself():
    q = _about((0.0, 0.0, 1.0), 0.7)
    pose = _ned("z", "x", (1.0, 2.0, 3.0), q)
    assert pose == pytest.approx([1.0, -2.0, -3.0, 0.0, 0.0, -0.7], abs=1e-12)


@settings(max_examples=100, deadline=None)
@given(
    q=st.tuples(*[st.floats(-1, 1)] * 4).filter(lambda q: sum(c * c for c in q) > 0.1),
    up_forward=st.sampled_from([("y", "x"), ("y", "-z"), ("y", "z"), ("z", "x"), ("z", "-y")]),
)
def test_quaternion_conversion_is_the_frame_change_of_the_rotation(q, up_forward):
    """q_zup = (M·v, w) must describe M·R·Mᵀ for any rotation R."""
    m = motive_to_zup(*up_forward)
    _, q_zup = zup_pose(m, (0.0, 0.0, 0.0), q)
    expected = m @ rotation_from_quaternion(q) @ m.T
    assert np.allclose(rotation_from_quaternion(q_zup), expected, atol=1e-9)


def test_uri_defaults_and_options():
    o = parse_natnet_uri("natnet://192.168.1.10?rigid_body=3")
    assert (o.server, o.command_port, o.rigid_body, o.unicast) == ("192.168.1.10", 1510, 3, False)
    assert (o.multicast_group, o.data_port, o.local, o.version) == (
        "239.255.42.99",
        1511,
        "0.0.0.0",
        None,
    )
    assert (o.up, o.forward) == ("y", "x")
    o = parse_natnet_uri(
        "natnet://10.0.0.2:1600?rigid_body=1&mode=unicast&local=10.0.0.5&version=4.1&up=z"
        "&forward=-y&data_port=9000&timeout=0.5"
    )
    assert (o.command_port, o.unicast, o.local, o.version) == (1600, True, "10.0.0.5", (4, 1))
    assert (o.up, o.forward, o.data_port, o.timeout_s) == ("z", "-y", 9000, 0.5)


@pytest.mark.parametrize(
    ("uri", "says"),
    [
        ("natnet://10.0.0.2", "rigid_body=ID"),
        ("natnet://10.0.0.2?rigid_body=x", "rigid_body='x'"),
        ("natnet://10.0.0.2?rigid_body=1&mode=broadcast", "mode='broadcast'"),
        ("natnet://10.0.0.2?rigid_body=1&version=2.9", "version='2.9'"),
        ("natnet://10.0.0.2?rigid_body=1&up=x", "up='x'"),
        ("natnet://10.0.0.2?rigid_body=1&forward=y", "forward='y'"),
        ("natnet://10.0.0.2?rigid_body=1&multicast=nope", "multicast='nope'"),
        ("natnet://10.0.0.2?rigid_body=1&data_port=70000", "data_port='70000'"),
        ("natnet://10.0.0.2?rigid_body=1&rigidbody=2", "unknown option"),
        ("natnet://?rigid_body=1", "SERVER_IP"),
    ],
)
def test_bad_uris_name_the_key_and_what_was_expected(uri, says):
    with pytest.raises(UserError, match="--mocap") as error:
        parse_natnet_uri(uri)
    assert says in str(error.value)


def test_the_readme_natnet_example_parses():
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    uris = re.findall(r"--mocap '(natnet://[^']+)'", readme)
    assert uris, "the README shows a natnet:// --mocap example"
    for uri in uris:
        assert parse_natnet_uri(uri).rigid_body >= 0


def test_mocap_readiness_band_follows_motives_rate():
    """A 120 Hz Motive sits on the edge of the emulator's 30-120 Hz band; its own band fits it."""
    rates = {"device heartbeat": 10.0, "telemetry": 50.0, "mocap": 121.0}
    assert any("mocap" in r for r in readiness_reasons(rates, DEFAULT_BANDS))
    natnet_rate = parse_natnet_uri("natnet://10.0.0.2?rigid_body=1").rate_hz
    assert natnet_rate == 120.0
    assert readiness_reasons(rates, with_mocap_band(DEFAULT_BANDS, natnet_rate)) == []
    bands = with_mocap_band(
        DEFAULT_BANDS, parse_natnet_uri("natnet://h?rigid_body=1&rate_hz=240").rate_hz
    )
    assert readiness_reasons({**rates, "mocap": 240.0}, bands) == []
    assert [b.name for b in bands] == [b.name for b in DEFAULT_BANDS]
    with pytest.raises(UserError, match="rate_hz"):
        parse_natnet_uri("natnet://h?rigid_body=1&rate_hz=0")
