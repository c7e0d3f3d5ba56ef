"""The station's motion-capture input: one sample type and the ONE frame conversion.

Any source of rigid-body poses (the emulator in sim_device, OptiTrack Motive through
station/mocap/natnet_source.py) hands the station `MocapSample`s in the z-up convention below, and
`MocapInput` turns them into the pose the estimators take: [p_ned_m (3), euler_rad (φ, θ, ψ; ZYX)
(3)]. The only other frame change in the station is at the NatNet boundary: one fixed rotation of
Motive's configurable axes (y-up or z-up) into this z-up world.

The convention (mirrored, not imported, by sim_device/mocap.py; a round-trip test checks both):
world z-up = x forward along the arena (= NED north), y left (= −east), z up (= −down); body FLU
(x forward, y left, z up); quaternion Hamilton, scalar last (qx, qy, qz, qw), rotating body vectors
into the world frame. NED = C·z-up and R_ned = C·R_zup·C with C = diag(1, −1, −1).

Yaw is unwrapped against the previous sample, so ψ stays continuous through ±180° (the MHE and
the controllers see no jump of 2π).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

_NED_FROM_ZUP = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class MocapSample:
    """One rigid-body report as motion capture gives it (z-up, metres, seconds)."""

    frame_number: int
    capture_time_s: float
    """The mocap system's timestamp of the exposure."""
    receive_time_s: float
    """When the station received it, on the station's clock."""
    position_zup_m: tuple[float, float, float]
    quaternion_xyzw: tuple[float, float, float, float]


def rotation_from_quaternion(q_xyzw: tuple[float, float, float, float]) -> np.ndarray:
    """Rotation matrix of a (normalised here) Hamilton quaternion, scalar last."""
    x, y, z, w = (float(c) for c in q_xyzw)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not n > 0 or not math.isfinite(n):
        raise ValueError(f"quaternion {q_xyzw} is not a rotation")
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def pose_ned_from_zup(
    position_zup_m: tuple[float, float, float], quaternion_xyzw: tuple[float, float, float, float]
) -> np.ndarray:
    """[p_ned_m, φ, θ, ψ] of a z-up position and quaternion; ψ in (−π, π]."""
    p_ned = _NED_FROM_ZUP @ np.asarray(position_zup_m, dtype=float)
    r = _NED_FROM_ZUP @ rotation_from_quaternion(quaternion_xyzw) @ _NED_FROM_ZUP
    phi = math.atan2(r[2, 1], r[2, 2])
    theta = -math.asin(max(-1.0, min(1.0, r[2, 0])))
    psi = math.atan2(r[1, 0], r[0, 0])
    return np.array([p_ned[0], p_ned[1], p_ned[2], phi, theta, psi])


class MocapInput:
    """Latest pose of the tracked body, in NED, with continuous yaw and reception bookkeeping."""

    def __init__(self) -> None:
        self.latest: MocapSample | None = None
        self._pose_ned: np.ndarray | None = None
        self.samples_received = 0
        self.frames_missed = 0
        """Gaps in the frame numbers (dropouts upstream)."""

    def push(self, sample: MocapSample) -> np.ndarray:
        """Take a sample in; returns its pose [p_ned_m, euler_rad] with ψ unwrapped."""
        pose = pose_ned_from_zup(sample.position_zup_m, sample.quaternion_xyzw)
        if self._pose_ned is not None and self.latest is not None:
            previous_psi = self._pose_ned[5]
            pose[5] = previous_psi + math.remainder(pose[5] - previous_psi, 2 * math.pi)
            self.frames_missed += max(0, sample.frame_number - self.latest.frame_number - 1)
        self.latest = sample
        self._pose_ned = pose
        self.samples_received += 1
        return pose.copy()

    @property
    def pose_ned(self) -> np.ndarray | None:
        """The latest pose, or None before the first sample."""
        return None if self._pose_ned is None else self._pose_ned.copy()

    def age_s(self, t_s: float) -> float:
        """How long ago the latest sample was received (inf before the first)."""
        return math.inf if self.latest is None else t_s - self.latest.receive_time_s
