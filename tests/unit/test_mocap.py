"""The mocap emulator (sim_device) and the station's mocap adapter agree on the z-up convention."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_device.mocap import MocapEmulator, MocapEmulatorConfig, pose_zup_from_ned
from station.mocap.adapter import MocapInput, MocapSample, pose_ned_from_zup

QUIET = MocapEmulatorConfig(position_noise_rms_m=0.0, orientation_noise_rms_rad=0.0, jitter_s=0.0)


def _state(p_ned, euler):
    return np.concatenate([p_ned, euler, np.zeros(6)])


def _sample(frame) -> MocapSample:
    return MocapSample(
        frame.frame_number,
        frame.capture_time_s,
        frame.delivery_time_s,
        frame.position_zup_m,
        frame.quaternion_xyzw,
    )


def test_round_trip_ned_to_zup_and_back_over_many_attitudes():
    rng = np.random.default_rng(3)
    for _ in range(500):
        p = rng.uniform(-5, 5, 3)
        euler = np.array(
            [rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5), rng.uniform(-math.pi, math.pi)]
        )
        p_zup, q = pose_zup_from_ned(p, euler)
        pose = pose_ned_from_zup(tuple(p_zup), tuple(q))
        np.testing.assert_allclose(pose[:3], p, atol=1e-12)
        np.testing.assert_allclose(pose[3:5], euler[:2], atol=1e-9)
        assert abs(math.remainder(pose[5] - euler[2], 2 * math.pi)) < 1e-9


def test_axes_are_z_up_x_forward_y_left():
    # 1.5 m altitude, 2 m to the right (NED east), 3 m forward.
    p_zup, q = pose_zup_from_ned([3.0, 2.0, -1.5], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(p_zup, [3.0, -2.0, 1.5])
    np.testing.assert_allclose(q, [0, 0, 0, 1], atol=1e-15)
    # Turning right (ψ = +90° in NED) is a negative rotation about z-up.
    _, q = pose_zup_from_ned([0, 0, 0], [0.0, 0.0, math.pi / 2])
    np.testing.assert_allclose(q, [0, 0, -math.sqrt(0.5), math.sqrt(0.5)], atol=1e-12)
    # Nose up (θ > 0 in NED) is a negative rotation about y-left.
    _, q = pose_zup_from_ned([0, 0, 0], [0.0, 0.2, 0.0])
    np.testing.assert_allclose(q, [0, -math.sin(0.1), 0, math.cos(0.1)], atol=1e-12)


def test_emulated_frames_pass_through_the_adapter_unchanged_without_noise():
    emulator = MocapEmulator(QUIET, seed=1)
    adapter = MocapInput()
    x = _state([1.0, -0.4, -1.5], [0.05, -0.1, 3.1])
    for _ in range(5):
        emulator.capture(x)
    for frame in emulator.delivered(1.0):
        pose = adapter.push(_sample(frame))
        np.testing.assert_allclose(pose, x[:6], atol=1e-12)
    assert adapter.samples_received == 5


def test_position_noise_is_0p8_mm_rms_per_axis_and_unbiased():
    emulator = MocapEmulator(MocapEmulatorConfig(), seed=7)
    x = _state([2.0, 0.3, -1.5], [0.0, 0.1, 0.2])
    errors, angle_errors = [], []
    for _ in range(6000):
        frame = emulator.capture(x)
        pose = pose_ned_from_zup(frame.position_zup_m, frame.quaternion_xyzw)
        errors.append(pose[:3] - x[:3])
        angle_errors.append(pose[3:] - x[3:6])
    errors = np.array(errors)
    rms = np.sqrt(np.mean(errors**2, axis=0))
    np.testing.assert_allclose(rms, 0.8e-3, rtol=0.05)
    assert np.all(np.abs(errors.mean(axis=0)) < 0.05e-3)
    angle_rms = np.sqrt(np.mean(np.array(angle_errors) ** 2, axis=0))
    np.testing.assert_allclose(angle_rms, math.radians(0.1), rtol=0.1)


def test_rate_latency_jitter_and_order():
    cfg = MocapEmulatorConfig(latency_s=0.01, jitter_s=0.004)
    emulator = MocapEmulator(cfg, seed=2)
    x = _state([0, 0, -1.5], [0, 0, 0])
    frames = [emulator.capture(x) for _ in range(600)]
    captures = np.array([f.capture_time_s for f in frames])
    np.testing.assert_allclose(np.diff(captures), 1 / 60, atol=1e-12)
    delays = np.array([f.delivery_time_s - f.capture_time_s for f in frames])
    assert delays.min() >= 0.01 and delays.max() <= 0.014 + 1e-12
    assert delays.std() > 0.0005
    deliveries = [f.delivery_time_s for f in frames]
    assert deliveries == sorted(deliveries)
    # Nothing is delivered before its time, everything after.
    assert emulator.delivered(0.0099) == []
    assert len(emulator.delivered(100.0)) == 600


def test_dropouts_leave_gaps_in_frame_numbers_that_the_adapter_counts():
    cfg = MocapEmulatorConfig(dropout_probability=0.05, dropout_burst_frames=3.0)
    emulator = MocapEmulator(cfg, seed=5)
    x = _state([0, 0, -1.5], [0, 0, 0])
    for _ in range(3000):
        emulator.capture(x)
    adapter = MocapInput()
    for frame in emulator.delivered(math.inf):
        adapter.push(_sample(frame))
    lost = emulator.frames_dropped / emulator.frames_captured
    # A burst starts with p = 0.05 per frame and lasts ~3 frames: ~13 % lost.
    assert 0.08 < lost < 0.2
    assert adapter.samples_received + emulator.frames_dropped == 3000
    # Only a trailing dropout is invisible to the receiver.
    assert emulator.frames_dropped - adapter.frames_missed < 20


def test_same_seed_same_frames_other_seed_other_noise():
    x = _state([0, 0, -1.5], [0, 0, 0])
    runs = []
    for seed in (11, 11, 12):
        emulator = MocapEmulator(MocapEmulatorConfig(dropout_probability=0.02), seed=seed)
        runs.append([emulator.capture(x) for _ in range(200)])
    assert runs[0] == runs[1]
    assert runs[0] != runs[2]


def test_yaw_is_unwrapped_through_180_degrees():
    emulator = MocapEmulator(QUIET, seed=0)
    adapter = MocapInput()
    psis = []
    for psi in np.linspace(3.0, 3.5, 20):
        emulator.capture(_state([0, 0, -1.5], [0, 0, psi]))
    for frame in emulator.delivered(math.inf):
        psis.append(adapter.push(_sample(frame))[5])
    np.testing.assert_allclose(psis, np.linspace(3.0, 3.5, 20), atol=1e-9)


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="rate_hz"):
        MocapEmulatorConfig(rate_hz=0)
    with pytest.raises(ValueError, match="not a rotation"):
        pose_ned_from_zup((0, 0, 0), (0, 0, 0, 0))
