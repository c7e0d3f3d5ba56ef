"""The motion-capture emulator's core: what an OptiTrack-like system reports about the true pose.

Pure and clock-free: the caller owns time. It asks `next_capture_s` when the next camera frame is
exposed, passes the true state at that instant to `capture(...)`, and collects with
`delivered(t_s)` the frames whose (latency + jitter) delivery time has come. The network
publisher (a later piece) and the lockstep runner (station/simulation/lockstep.py) are the two
shells around it.

Frame convention (the contract with the station's adapter, station/mocap/adapter.py; a round-trip
test in tests/unit/test_mocap.py keeps the two sides in agreement without either importing the
other):

- World frame "z-up", as Motive streams it with its Z-up setting: x forward along the arena
  (= NED north, the flight direction), y to the left (= −NED east), z up (= −NED down). It is
  NED rotated by 180° about x: p_zup = C p_ned with C = diag(1, −1, −1).
- Rigid-body frame FLU (x forward, y left, z up), the same 180° turn of the body FRD frame, so
  R_zup = C R_ned C where R_ned is body FRD → NED. In ZYX Euler terms roll is unchanged and pitch
  and yaw change sign.
- Quaternion: Hamilton, unit, scalar LAST (qx, qy, qz, qw) as NatNet sends it, rotating body-frame
  vectors into the world frame; qw ≥ 0 (the sign is otherwise arbitrary).
- Units: metres and seconds.

Noise: `position_noise_rms_m` is the RMS error on EACH axis (0.8 mm, the paper's figure, read per
axis, the pessimistic reading); orientation noise is a random body-frame rotation vector with
`orientation_noise_rms_rad` per axis. Frames are numbered from 0 at the first capture; a dropped
frame keeps its number (the stream shows a gap, as a real system's does). Delivery preserves order
(a frame never overtakes an earlier one). Everything random comes from one seeded generator.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from firmware_protocol.state import EULER, P_NED
from sim_device.dynamics import rotation_body_to_ned

ZUP_FROM_NED = np.diag([1.0, -1.0, -1.0])
"""C: NED (and FRD) vectors to z-up (and FLU); its own inverse."""


@dataclass(frozen=True)
class MocapEmulatorConfig:
    rate_hz: float = 60.0
    position_noise_rms_m: float = 0.8e-3
    orientation_noise_rms_rad: float = math.radians(0.1)
    latency_s: float = 0.005
    """Capture-to-delivery delay (exposure, processing, network)."""
    jitter_s: float = 0.001
    """Extra delay per frame, uniform in [0, jitter_s]."""
    dropout_probability: float = 0.0
    """Probability that a dropout burst starts at a given frame."""
    dropout_burst_frames: float = 1.0
    """Mean length of a dropout burst in frames (geometric)."""
    start_s: float = 0.0
    """Time of frame 0."""

    def __post_init__(self) -> None:
        checks = (
            ("rate_hz", self.rate_hz > 0),
            ("position_noise_rms_m", self.position_noise_rms_m >= 0),
            ("orientation_noise_rms_rad", self.orientation_noise_rms_rad >= 0),
            ("latency_s", self.latency_s >= 0),
            ("jitter_s", self.jitter_s >= 0),
            ("dropout_probability", 0 <= self.dropout_probability < 1),
            ("dropout_burst_frames", self.dropout_burst_frames >= 1),
        )
        for name, ok in checks:
            if not ok:
                raise ValueError(f"MocapEmulatorConfig.{name} out of range: {getattr(self, name)}")


@dataclass(frozen=True)
class MocapFrame:
    """One rigid-body report, in the z-up convention of the module docstring."""

    frame_number: int
    capture_time_s: float
    """When the cameras exposed the frame (the mocap's own timestamp)."""
    delivery_time_s: float
    """When the frame reaches the receiver."""
    position_zup_m: tuple[float, float, float]
    quaternion_xyzw: tuple[float, float, float, float]


def quaternion_from_rotation(r: np.ndarray) -> np.ndarray:
    """(qx, qy, qz, qw) of a rotation matrix, qw ≥ 0 (Shepperd's method: stable for any angle)."""
    trace = r[0, 0] + r[1, 1] + r[2, 2]
    if trace > 0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, s / 4]
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q = [s / 4, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s, (r[2, 1] - r[1, 2]) / s]
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        q = [(r[0, 1] + r[1, 0]) / s, s / 4, (r[1, 2] + r[2, 1]) / s, (r[0, 2] - r[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        q = [(r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, s / 4, (r[1, 0] - r[0, 1]) / s]
    quat = np.array(q)
    quat /= np.linalg.norm(quat)
    return -quat if quat[3] < 0 else quat


def _rotation_from_vector(rotvec: np.ndarray) -> np.ndarray:
    """exp([rotvec]×) by Rodrigues' formula."""
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-12:
        return np.eye(3)
    k = rotvec / angle
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx


def pose_zup_from_ned(p_ned_m: Any, euler_rad: Any) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free z-up position and (qx, qy, qz, qw) of a NED position and ZYX Euler angles."""
    p_zup = ZUP_FROM_NED @ np.asarray(p_ned_m, dtype=float)
    return p_zup, quaternion_from_rotation(_rotation_flu_to_zup(euler_rad))


def _rotation_flu_to_zup(euler_rad: Any) -> np.ndarray:
    """R_zup = C R_ned C: the body FLU → world z-up rotation of NED ZYX Euler angles."""
    return ZUP_FROM_NED @ rotation_body_to_ned(euler_rad) @ ZUP_FROM_NED


class MocapEmulator:
    """Frames of one rigid body at `rate_hz`, with noise, latency, jitter and dropouts; seeded."""

    def __init__(self, config: MocapEmulatorConfig | None = None, seed: int = 0):
        self.config = config or MocapEmulatorConfig()
        self._rng = np.random.default_rng(seed)
        self._frame_number = 0
        self._dropout_left = 0
        self._last_delivery_s = -math.inf
        self._in_flight: deque[MocapFrame] = deque()
        self.frames_captured = 0
        self.frames_dropped = 0

    @property
    def next_capture_s(self) -> float:
        """When the next frame is exposed; computed from the frame number so it never drifts."""
        return self.config.start_s + self._frame_number / self.config.rate_hz

    def capture(self, x_true: Any) -> MocapFrame | None:
        """Expose frame `next_capture_s` of the true state x (12, NED, MODEL.md layout).

        Returns the frame as it will be delivered, or None when it is lost in a dropout.
        """
        cfg = self.config
        t_capture = self.next_capture_s
        number = self._frame_number
        self._frame_number += 1
        self.frames_captured += 1
        # Draw every random number each frame, dropped or not, so that the noise of frame k does
        # not depend on the dropout settings (runs that differ only in dropouts stay comparable).
        pos_noise = self._rng.normal(0.0, cfg.position_noise_rms_m, 3)
        rot_noise = self._rng.normal(0.0, cfg.orientation_noise_rms_rad, 3)
        jitter = self._rng.uniform(0.0, cfg.jitter_s) if cfg.jitter_s > 0 else 0.0
        burst_start = self._rng.random() < cfg.dropout_probability
        burst_length = self._rng.geometric(1.0 / cfg.dropout_burst_frames)
        if self._dropout_left == 0 and burst_start:
            self._dropout_left = int(burst_length)
        if self._dropout_left > 0:
            self._dropout_left -= 1
            self.frames_dropped += 1
            return None

        x = np.asarray(x_true, dtype=float)
        p_zup = ZUP_FROM_NED @ x[P_NED] + pos_noise
        r_zup = _rotation_flu_to_zup(x[EULER]) @ _rotation_from_vector(rot_noise)
        quat = quaternion_from_rotation(r_zup)
        delivery = max(t_capture + cfg.latency_s + jitter, self._last_delivery_s)
        self._last_delivery_s = delivery
        frame = MocapFrame(
            frame_number=number,
            capture_time_s=t_capture,
            delivery_time_s=delivery,
            position_zup_m=(float(p_zup[0]), float(p_zup[1]), float(p_zup[2])),
            quaternion_xyzw=(float(quat[0]), float(quat[1]), float(quat[2]), float(quat[3])),
        )
        self._in_flight.append(frame)
        return frame

    def delivered(self, t_s: float) -> list[MocapFrame]:
        """The frames that have arrived by `t_s` and were not collected yet, oldest first."""
        out = []
        while self._in_flight and self._in_flight[0].delivery_time_s <= t_s:
            out.append(self._in_flight.popleft())
        return out
