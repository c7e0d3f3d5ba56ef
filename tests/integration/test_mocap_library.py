"""mocap:// through the real motioncapture library (its mock back end) and the real adapter, and
the library's blocking connect against addresses where no server answers."""

from __future__ import annotations

import math
import os
import signal
import time

import numpy as np
import pytest

from station.common.errors import UserError
from station.mocap.adapter import MocapInput
from station.mocap.sources import open_mocap
from station.runtime.flight_state import (
    DEFAULT_BANDS,
    FlightState,
    FlightStateMachine,
    Intent,
    IntentKind,
)
from station.runtime.pose_sources import with_mocap_band

pytest.importorskip("motioncapture")

S = math.sqrt(0.5)
BODIES = f"other(9,9,9,1,0,0,0);blimp(1,2,3,{S},0,0,{S})"
"""The mock's bodies: name(x,y,z,qw,qx,qy,qz), the scalar first; blimp yawed +90° about up."""


def _wait(source, t_s: float) -> list:
    samples, end = [], time.monotonic() + t_s
    while time.monotonic() < end:
        samples += source.poll()
        time.sleep(0.01)
    return samples


def test_mock_poses_come_through_the_adapter_by_body_name():
    source = open_mocap(f"mocap://mock?body=blimp&frequency=100&rigid_bodies={BODIES}")
    try:
        samples = _wait(source, 0.4)
        assert samples and source.problems(time.monotonic()) == []
    finally:
        source.close()
    frames = [s.frame_number for s in samples]
    assert frames == list(range(frames[0], frames[0] + len(frames)))
    pose = MocapInput().push(samples[-1])
    # z-up (1, 2, 3) is NED (1, -2, -3); +90° yaw about up is ψ = -90° in NED.
    np.testing.assert_allclose(pose, [1, -2, -3, 0, 0, -math.pi / 2], atol=1e-6)
    assert source.nominal_rate_hz == 100.0 and source.untracked == 0


def test_the_axes_of_a_y_up_system_are_converted_in_the_adapter():
    # A y-up system (Motive's default): its (1, 2, 3) is 2 m up, 3 m to the station's right.
    uri = "mocap://mock?body=blimp&up=y&rigid_bodies=blimp(1,2,3,1,0,0,0)"
    source = open_mocap(uri)
    try:
        samples = _wait(source, 0.3)
    finally:
        source.close()
    np.testing.assert_allclose(MocapInput().push(samples[-1]), [1, 3, -2, 0, 0, 0], atol=1e-6)


def test_a_missing_body_is_reported_naming_what_the_stream_has():
    source = open_mocap("mocap://mock?body=blimp&rigid_bodies=other(0,0,0,1,0,0,0)")
    try:
        samples = _wait(source, 0.5)
        problems = source.problems(time.monotonic())
    finally:
        source.close()
    assert samples == []
    assert problems == ["mocap: rigid body 'blimp' not in the stream from the mock (has: other)"], (
        problems
    )
    assert source.untracked > 10


def test_a_stalled_stream_is_reported_and_clears_when_it_resumes():
    source = open_mocap(f"mocap://mock?body=blimp&frequency=100&rigid_bodies={BODIES}")
    try:
        assert _wait(source, 0.3)
        os.kill(source.worker_pid, signal.SIGSTOP)  # the mocap server freezes
        stopped = time.monotonic()
        problems: list[str] = []
        while not problems and time.monotonic() - stopped < 5:
            _wait(source, 0.025)
            problems = source.problems(time.monotonic())
        assert problems and problems[0].startswith("mocap stalled: no frame from the mock for")
        assert source.stalls == 1
        os.kill(source.worker_pid, signal.SIGCONT)
        assert _wait(source, 0.3)
        assert source.problems(time.monotonic()) == []
    finally:
        os.kill(source.worker_pid, signal.SIGCONT)
        source.close()


def test_readiness_refuses_arming_on_a_missing_body():
    source = open_mocap("mocap://mock?body=blimp&rigid_bodies=other(0,0,0,1,0,0,0)")
    try:
        _wait(source, 0.5)
        machine = FlightStateMachine(with_mocap_band(DEFAULT_BANDS, source.nominal_rate_hz))
        machine.on_identity(1, 0.0)
        # Every rate in its band: only the source's problem holds the vehicle.
        rates = {b.name: (b.low_hz + b.high_hz) / 2 for b in machine.bands}
        machine.on_rates(rates, 0.0, 1.0, holds=source.problems(time.monotonic()))
    finally:
        source.close()
    assert machine.state is FlightState.CONNECTED
    decision = machine.apply_intent(Intent(IntentKind.ARM), 1.0)
    assert not decision.accepted and "rigid body 'blimp' not in the stream" in decision.reason
    machine.on_rates(rates, 0.0, 1.1, holds=())
    assert machine.state is FlightState.READY  # the same rates without the problem: ready


@pytest.mark.parametrize(
    ("system", "address"), [("vicon", "127.0.0.1"), ("optitrack", "192.0.2.1")]
)
def test_no_server_ends_within_the_timeout_naming_the_address(system, address):
    # Both back ends' connect loop until a server answers (192.0.2.1 is TEST-NET: nothing there).
    uri = f"mocap://{system}?host={address}&body=blimp&timeout=1"
    started = time.monotonic()
    with pytest.raises(UserError) as caught:
        open_mocap(uri)
    print(f"{system} at {address}: refused after {time.monotonic() - started:.2f} s")
    text = str(caught.value)
    assert f"no connection to the {system} server at {address} within 1 s" in text


def test_a_library_error_is_passed_on_in_its_words():
    with pytest.raises(UserError, match="Error connecting QTM on address: 127.0.0.1:22222"):
        open_mocap("mocap://qualisys?host=127.0.0.1&body=blimp&timeout=5")
