"""The station's motion-capture input: one sample type and the ONE frame conversion.

Any source of rigid-body poses (the emulator in sim_device, OptiTrack Motive through
station/mocap/natnet_source.py) hands the station `MocapSample`s in the z-up convention below, and
`MocapInput` turns them into the pose the estimators take: [p_ned_m (3), euler_rad (φ, θ, ψ; ZYX)
(3)]. A mocap system whose world axes differ (Motive's default y-up; any system's forward along
another axis than the arena's) is brought into this z-up world by one fixed rotation made here,
`axes_to_zup(up, forward)` applied by `zup_pose`; the sources (NatNet, the motioncapture
library) only name their axes. `zup_from_pose_ned` is the inverse, for a recorded pose streamed
back as a sample (station/mocap/replay.py). No other module converts frames.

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
_AXES = {"x": 0, "y": 1, "z": 2}


def axes_to_zup(up: str = "z", forward: str = "x") -> np.ndarray:
    """M, the rotation taking a mocap system's world axes to the station's z-up (forward, left,
    up): `up` names the system's up axis (y or z), `forward` the system's axis (±x, ±y, ±z)
    that points along the arena's +x (the station's forward, NED north). ValueError saying what
    is wrong otherwise.

    Because a rigid body's axes coincide with the system's world axes at the pose it was created
    in, R_zup = M·R·Mᵀ, i.e. q_zup = (M·q_xyz, q_w): create (or reset) the body with the vehicle
    level and its nose along the arena's +x, so its axes become FLU."""
    if up not in ("y", "z"):
        raise ValueError(f"up={up!r}: expected y or z")
    sign = -1.0 if forward.startswith("-") else 1.0
    axis = forward.lstrip("+-")
    if axis not in _AXES or axis == up:
        raise ValueError(f"forward={forward!r}: expected ±x, ±y or ±z, not the up axis {up}")
    f = np.zeros(3)
    f[_AXES[axis]] = sign
    u = np.zeros(3)
    u[_AXES[up]] = 1.0
    return np.vstack([f, np.cross(u, f), u])


def zup_pose(
    m: np.ndarray,
    position_m: tuple[float, float, float],
    quaternion_xyzw: tuple[float, float, float, float],
) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    """A mocap system's position and quaternion (scalar last) in the station's z-up world, by the
    rotation `m` of `axes_to_zup`."""
    p = m @ np.asarray(position_m, dtype=float)
    v = m @ np.asarray(quaternion_xyzw[:3], dtype=float)
    return (float(p[0]), float(p[1]), float(p[2])), (
        float(v[0]),
        float(v[1]),
        float(v[2]),
        float(quaternion_xyzw[3]),
    )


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


def zup_from_pose_ned(
    pose_ned: np.ndarray,
) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    """The z-up position and quaternion (scalar last) of a pose [p_ned_m, φ, θ, ψ]: the inverse
    of `pose_ned_from_zup` (ψ comes back in (−π, π])."""
    pose = np.asarray(pose_ned, dtype=float)
    phi, theta, psi = (float(a) for a in pose[3:6])
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    cp, sp = math.cos(theta / 2), math.sin(theta / 2)
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    # The NED attitude (ZYX), then R_zup = C·R_ned·C: the vector part's y and z change sign.
    w = cr * cp * cy + sr * sp * sy
    x = sr * cp * cy - cr * sp * sy
    y = cr * sp * cy + sr * cp * sy
    z = cr * cp * sy - sr * sp * cy
    p = _NED_FROM_ZUP @ pose[:3]
    return (float(p[0]), float(p[1]), float(p[2])), (x, -y, -z, w)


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
