"""The mocap:// and replay:// URIs, the adapter's inverse, the replay's schedule (no process)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from station.common.errors import UserError
from station.common.flight_csv import load_flight
from station.mocap import library
from station.mocap.adapter import MocapInput, axes_to_zup, pose_ned_from_zup, zup_from_pose_ned
from station.mocap.library import parse_library_uri
from station.mocap.replay import ReplayStream, parse_replay_uri
from station.mocap.sources import open_mocap

DATA = Path(__file__).resolve().parents[3] / "shared" / "data" / "rgblimp-flights"


def test_library_uri_options():
    o = parse_library_uri("mocap://vicon?host=192.168.1.5&body=blimp&rate_hz=200&stall=0.1")
    assert (o.system, o.host, o.body, o.rate_hz, o.stall_s) == ("vicon", "192.168.1.5", "blimp",
                                                                200.0, 0.1)  # fmt: skip
    assert o.cfg == {"hostname": "192.168.1.5"}
    assert (o.up, o.forward, o.timeout_s) == ("z", "x", 5.0)
    mock = parse_library_uri("mocap://mock?body=b&rigid_bodies=b(0,0,0,1,0,0,0)&frequency=50")
    assert mock.rate_hz == 50.0 and mock.cfg == {"rigid_bodies": "b(0,0,0,1,0,0,0)",
                                                 "frequency": "50"}  # fmt: skip
    assert parse_library_uri("mocap://optitrack?host=h&body=b").rate_hz == 120.0


MISTAKES = [
    ("mocap://kinect?host=h&body=b", "SYSTEM one of mock, optitrack, qualisys, vicon, vrpn"),
    ("mocap://vicon?host=h", "body=NAME"),
    ("mocap://vicon?body=b", "host=ADDRESS"),
    ("mocap://vicon?host=h&body=b&port_command=1", "unknown option ['port_command']"),
    ("mocap://mock?body=b&frequency=fast", "frequency='fast'"),
    ("mocap://vicon?host=h&body=b&up=x", "up='x'"),
    ("mocap://vicon?host=h&body=b&forward=z", "forward='z'"),
    ("mocap://vicon?host=h&body=b&timeout=0", "timeout='0'"),
    ("mocap://vicon?host=h&body=b&rate_hz=-1", "rate_hz='-1'"),
    ("mocap://vicon/x?host=h&body=b", "unexpected path"),
    ("replay://", "replay://FILE"),
    ("replay://flight.txt", "neither an MCAP flight log"),
    ("replay://f.csv?speed=0", "speed='0'"),
    ("replay://f.csv?loop=yes", "loop='yes'"),
    ("replay://f.csv?pace=2", "unknown option ['pace']"),
    ("replay://f.mcap?rate_hz=30", "rate_hz is for a CSV"),
]


@pytest.mark.parametrize(("uri", "words"), MISTAKES)
def test_uri_mistakes_are_worded(uri, words):
    parse = parse_replay_uri if uri.startswith("replay:") else parse_library_uri
    with pytest.raises(UserError) as caught:
        parse(uri)
    assert words in str(caught.value) and uri in str(caught.value)


def test_a_station_without_the_library_names_the_pip_command(monkeypatch):
    monkeypatch.setattr(library, "library_available", lambda: False)
    with pytest.raises(UserError) as caught:
        open_mocap("mocap://mock?body=b")
    assert "pip install 'rgblimp-station[mocap]'" in str(caught.value)


def test_replay_uri_takes_relative_and_absolute_paths():
    assert parse_replay_uri("replay://logs/a.mcap?speed=2").path == Path("logs/a.mcap")
    o = parse_replay_uri("replay:///data/f.csv?loop=1")
    assert (o.path, o.loop, o.speed) == (Path("/data/f.csv"), True, 1.0)
    with pytest.raises(UserError, match="no such file"):
        open_mocap("replay:///nowhere/f.csv")


def test_zup_from_pose_ned_inverts_the_adapter():
    rng = np.random.default_rng(3)
    for _ in range(200):
        pose = np.array([*rng.normal(size=3), rng.uniform(-3, 3), rng.uniform(-1.5, 1.5),
                         rng.uniform(-3.1, 3.1)])  # fmt: skip
        back = pose_ned_from_zup(*zup_from_pose_ned(pose))
        np.testing.assert_allclose(back, pose, atol=1e-9)
    # Level, nose north, 1.5 m up: z-up (0, 0, 1.5), identity attitude.
    p, q = zup_from_pose_ned(np.array([0.0, 0.0, -1.5, 0.0, 0.0, 0.0]))
    assert p == (0.0, -0.0, 1.5) and q == (0.0, -0.0, -0.0, 1.0)


def test_axes_to_zup_y_up():
    # Motive's default: y up, x forward -> the station's left is Motive's -z.
    np.testing.assert_array_equal(axes_to_zup("y", "x"), [[1, 0, 0], [0, 0, -1], [0, 1, 0]])


class _Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


@pytest.mark.parametrize("speed", [1.0, 2.0])
def test_csv_replay_hands_out_the_recorded_poses_at_60_hz(speed):
    path = DATA / "flight_121.csv"
    flight = load_flight(path)
    clock = _Clock()
    source = ReplayStream(f"replay://{path}?speed={speed:g}", clock=clock)
    assert source.nominal_rate_hz == pytest.approx(60.0 * speed)
    adapter = MocapInput()
    first = source.poll()  # starts the replay: the first record is due at once
    assert len(first) == 1
    clock.t += 0.5
    samples = first + source.poll()
    # Records 0..k with k / 60 <= 0.5 * speed are due (the schedule, not the wall clock).
    assert len(samples) == math.floor(0.5 * speed * 60 + 1e-9) + 1
    for k, sample in enumerate(samples):
        assert sample.frame_number == k
        assert sample.receive_time_s == pytest.approx(100.0 + k / 60 / speed)
        pose = adapter.push(sample)
        np.testing.assert_allclose(pose, flight.states[k, :6], atol=1e-9)
    clock.t += 1000.0
    rest = source.poll()
    assert len(samples) + len(rest) == len(flight.states)
    assert source.finished and "over" in source.problems(clock.t)[0]


def test_csv_replay_loops_with_frame_numbers_going_on():
    path = DATA / "flight_121.csv"
    clock = _Clock()
    source = ReplayStream(f"replay://{path}?speed=10&loop=1", clock=clock)
    n = len(source.recording.times_s)
    source.poll()
    clock.t += 1.5 * source.duration_s / 10
    frames = [s.frame_number for s in source.poll()]
    assert frames[-1] > n and frames == list(range(1, frames[-1] + 1))
    assert not source.finished and source.problems(clock.t) == []
