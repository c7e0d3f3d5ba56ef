"""The mocap datagram (firmware_protocol/mocap_wire.py): the emulator writes it, the station reads
it into the pose the estimators take."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_protocol import mocap_wire
from sim_device.mocap import MocapEmulator, MocapEmulatorConfig
from station.mocap import datagram as mocap_stream
from station.mocap.adapter import MocapInput


def test_the_datagram_is_76_bytes():
    assert mocap_wire.SIZE == 76


def test_emulated_frames_reach_the_station_pose_through_the_wire():
    x = np.zeros(12)
    x[0:3] = [1.5, -0.4, -1.2]
    x[3:6] = [0.1, -0.2, 2.9]
    exact = MocapEmulatorConfig(position_noise_rms_m=0.0, orientation_noise_rms_rad=0.0)
    emulator = MocapEmulator(exact, seed=1)
    station = MocapInput()
    for _ in range(3):
        frame = emulator.capture(x)
        data = mocap_wire.encode(
            mocap_wire.MocapDatagram(
                body_id=7,
                frame_number=frame.frame_number,
                capture_time_us=round(frame.capture_time_s * 1e6),
                position_zup_m=frame.position_zup_m,
                quaternion_xyzw=frame.quaternion_xyzw,
            )
        )
        assert mocap_wire.decode(data).frame_number == frame.frame_number
        body, sample, valid = mocap_stream.parse_datagram(data, receive_time_s=12.0)
        assert body == 7 and valid and sample.receive_time_s == 12.0
        assert sample.capture_time_s == pytest.approx(frame.capture_time_s, abs=1e-6)
        pose = station.push(sample)
    assert np.allclose(pose[:3], x[:3], atol=1e-12)
    assert np.allclose(pose[3:5], x[3:5], atol=1e-9)
    assert math.remainder(pose[5] - x[5], 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize(
    "mutate",
    [lambda d: d[:-1], lambda d: b"XXXX" + d[4:], lambda d: d[:4] + b"\x02" + d[5:],
     lambda d: d[:5] + b"\x80" + d[6:]],
)  # fmt: skip
def test_both_sides_refuse_what_is_not_a_mocap_datagram(mutate):
    good = mocap_wire.encode(
        mocap_wire.MocapDatagram(1, 5, 100, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0))
    )
    bad = mutate(good)
    with pytest.raises(mocap_wire.MocapWireError):
        mocap_wire.decode(bad)
    with pytest.raises(ValueError):
        mocap_stream.parse_datagram(bad, 0.0)
