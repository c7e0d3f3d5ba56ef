"""The dashboard's 3D scene: the arena, the fan, the blimp, its trail and the wind arrows.

The viewer shows the mocap-like z-up world (x along the arena, y left, z up) because that is how
people look at the room; the station's NED values are converted here, for display only
(`zup_from_ned`, `wxyz_from_euler_ned`), the one place in ui that converts frames.
Threads: `ArenaScene.update` runs on the dashboard's update thread.
"""

from __future__ import annotations

import math

import numpy as np
import viser
import viser.transforms as tf

from firmware_protocol.state import EULER, P_NED
from station.params.arena import Arena
from station.runtime.snapshot import StationSnapshot

_C = np.diag([1.0, -1.0, -1.0])


def zup_from_ned(v: tuple[float, ...] | np.ndarray) -> np.ndarray:
    return _C @ np.asarray(v[:3], dtype=float)


def wxyz_from_euler_ned(phi: float, theta: float, psi: float) -> np.ndarray:
    """Orientation (z-up world, body FLU) of a NED ZYX Euler attitude (body FRD)."""
    r_ned = tf.SO3.from_z_radians(psi) @ tf.SO3.from_y_radians(theta) @ tf.SO3.from_x_radians(phi)
    return tf.SO3.from_matrix(_C @ r_ned.as_matrix() @ _C).wxyz


class ArenaScene:
    """Scene nodes of one viser server; `update(snapshot)` moves them."""

    def __init__(self, server: viser.ViserServer, wind: str | None, arena: Arena) -> None:
        scene = server.scene
        length, half_width = arena.limits.length_m, arena.limits.lateral_limit_m
        scene.set_up_direction("+z")
        # Behind and above the releaser, looking down the arena.
        server.initial_camera.position = (-2.5, -4.5, 3.5)
        server.initial_camera.look_at = (3.0, 0.0, 0.8)
        server.initial_camera.up = (0.0, 0.0, 1.0)
        scene.add_grid(
            "/arena/floor", width=length, height=2 * half_width, cell_size=0.5,
            position=(length / 2, 0.0, 0.0), plane_color=(235, 235, 225),
            plane_opacity=0.6, cell_color=(150, 150, 150), section_color=(90, 90, 90),
        )  # fmt: skip
        self._add_boundaries(scene, length, half_width)
        fans = {"headwind": arena.fans.headwind, "crosswind": arena.fans.crosswind}
        kind = (wind or "").split("-", 1)[0]
        if kind in fans:
            scene.add_box(
                "/arena/fan", color=(90, 90, 200), dimensions=(0.25, 0.25, 1.0),
                position=tuple(zup_from_ned(fans[kind].position_ned_m)),
            )  # fmt: skip
            scene.add_label("/arena/fan/label", f"fan ({wind})", position=(0.0, 0.0, 0.6))
        self.blimp = scene.add_frame("/blimp", axes_length=0.3, axes_radius=0.01)
        scene.add_icosphere(
            "/blimp/hull", radius=1.0, scale=(0.35, 0.2, 0.2), color=(120, 160, 230),
            opacity=0.9,
        )  # fmt: skip
        self.truth = scene.add_icosphere("/truth", radius=0.04, color=(0, 160, 0), visible=False)
        self.trail = scene.add_line_segments(
            "/trail", points=np.zeros((1, 2, 3)), colors=(255, 140, 0), thickness=0.02
        )
        self.wind_hat = scene.add_arrows(
            "/wind/estimate", points=np.zeros((1, 2, 3)), colors=(220, 30, 30), visible=False
        )
        self.wind_true = scene.add_arrows(
            "/wind/truth", points=np.zeros((1, 2, 3)), colors=(30, 160, 30), visible=False
        )
        self._trail_len = -1

    @staticmethod
    def _add_boundaries(scene: viser.SceneApi, length: float, y: float) -> None:
        """The lateral limits |y| (the abort rule) and the arena's end, as red lines."""
        corners = [(0, -y, 0), (length, -y, 0), (length, y, 0), (0, y, 0)]
        segments = np.array([[corners[i], corners[(i + 1) % 4]] for i in range(3)], dtype=float)
        scene.add_line_segments("/arena/limits", segments, colors=(200, 40, 40), thickness=0.02)

    def update(self, snap: StationSnapshot) -> None:
        if snap.pose_ned is not None:
            p = snap.pose_ned
            self.blimp.position = tuple(zup_from_ned(p[P_NED]))
            self.blimp.wxyz = tuple(wxyz_from_euler_ned(*p[EULER]))
        if snap.truth_p_ned_m is not None:
            self.truth.position = tuple(zup_from_ned(snap.truth_p_ned_m))
            self.truth.visible = True
        trail = snap.trail_ned_m
        if len(trail) >= 2 and len(trail) != self._trail_len:
            pts = (_C @ np.asarray(trail, dtype=float).T).T
            self.trail.points = np.stack([pts[:-1], pts[1:]], axis=1)
            self._trail_len = len(trail)
        origin = self.blimp.position
        for handle, wind in ((self.wind_hat, snap.wind_hat_ned_mps),
                             (self.wind_true, snap.wind_true_ned_mps)):  # fmt: skip
            if wind is None or not all(math.isfinite(v) for v in wind):
                continue
            tip = np.asarray(origin) + zup_from_ned(wind)  # 1 m of arrow per m/s
            handle.points = np.array([[origin, tip]], dtype=float)
            handle.visible = True
