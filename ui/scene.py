"""The dashboard's 3D scene: the arena, the vehicle, its trail, the MPC's plan and the wind met.

The viewer shows the mocap-like z-up world (x along the arena, y left, z up) because that is how
people look at the room; the station's NED values are converted here, for display only
(`zup_from_ned`, `wxyz_from_euler_ned`), the one place in ui that converts frames.

What is drawn:
- the floor, the |y| = lateral limit walls (translucent red: the abort rule), the arena's end,
  the y = 0 reference line at the release altitude (the target);
- the fans of the wind flown, with their jet regions (the plane jet's half-width: outlet
  half-width + spread × distance, the emulator's wind model): the snapshot's `fans` where the
  station knows them (simulation: the emulated vehicle's wind, a wind file's fans included;
  redrawn when they change, as after "Fly again" in another wind), else the fan the dashboard's
  `wind` names (a headwind-* or crosswind-* run, where the arena file puts it);
- the vehicle once the first pose has come (nothing before, not even the ground truth's
  marker, an orange dot where the simulation has the vehicle): the envelope, the arm's base and
  backbone, the moving mass where the device's reported δx, δy put it (the controller model's
  r̄(δ), station/model/dynamics.py), the propeller, and its body axes;
- the trail (the last 20 s of mocap positions), redrawn at 5 Hz while poses are added, also
  once its buffer is full and it scrolls (the snapshot's `trail_count`);
- the controller's predicted path for its horizon (magenta, a dot at its end; 0.5 s ahead, so
  it starts inside the envelope, drawn translucent to show it) and its shadow on the floor,
  hidden when no plan is in force;
- the wind met: every `WIND_SPACING_M` of the path flown, the estimate (blue) and, in
  simulation, the true wind (orange) beside it, `ARROW_M_PER_MPS` metres of arrow per m/s,
  horizontal components only (the vertical one is in the plots); the legend says so;
- a loaded arena wind map (station/estimation/wind_map.py, `WindMap.arrows`), green: every
  `MAP_SPACING_M` over the corridor where the map is confident, at the height it knows best.

Threads: `ArenaScene.update` runs on the dashboard's update thread.
"""

from __future__ import annotations

import math

import numpy as np
import viser
import viser.transforms as tf

from firmware_protocol.state import EULER, P_NED
from station.estimation.wind_map import WindMap
from station.params.arena import Arena
from station.params.vehicle import VehicleParams
from station.runtime.snapshot import DrawnFan, StationSnapshot, WindSample

_C = np.diag([1.0, -1.0, -1.0])
WIND_SPACING_M = 0.3
"""Path flown between two wind samples on the map."""
ARROW_M_PER_MPS = 0.5
WIND_SAMPLES = 200
TRAIL_EVERY = 3
"""The trail is redrawn every this many updates (5 Hz at the dashboard's 15 Hz)."""
MAP_SPACING_M = 0.4
ESTIMATE, TRUTH, PLAN, TRAIL = (40, 110, 235), (240, 120, 0), (200, 0, 200), (60, 60, 60)
MAP = (30, 160, 60)
LEGEND = (
    "**Scene**: 🟪 MPC plan (its horizon) · ⬛ trail (20 s) · 🟦 wind estimate ·"
    " 🟧 true wind (simulation) · 🟩 wind map (loaded, where it is confident) ·"
    f" arrows {ARROW_M_PER_MPS:g} m per m/s, horizontal part,"
    f" every {WIND_SPACING_M:g} m flown · red walls: |y| limit · dashed: y = 0 at the target"
    " altitude · body axes: x red, y green, z blue"
)


def zup_from_ned(v: tuple[float, ...] | np.ndarray) -> np.ndarray:
    return _C @ np.asarray(v[:3], dtype=float)


def wxyz_from_euler_ned(phi: float, theta: float, psi: float) -> np.ndarray:
    """Orientation (z-up world, body FLU) of a NED ZYX Euler attitude (body FRD)."""
    r_ned = tf.SO3.from_z_radians(psi) @ tf.SO3.from_y_radians(theta) @ tf.SO3.from_x_radians(phi)
    return tf.SO3.from_matrix(_C @ r_ned.as_matrix() @ _C).wxyz


def mass_position_frd_m(params: VehicleParams | None, dx_mm: float, dy_mm: float) -> np.ndarray:
    """Where the moving mass sits (body FRD, m) for δx, δy: the continuum arm's r̄(δ) of the
    controller model (a backbone of length L bent by γ = |δ|/d under its base at depth h)."""
    arm = None if params is None else params.arm
    if arm is None:
        return np.array([0.0, 0.0, 0.45])
    dx, dy = dx_mm / 1000.0, dy_mm / 1000.0
    d, length = arm.cable_distance_m, arm.backbone_length_m
    gamma = math.hypot(dx, dy) / d
    f1 = 0.5 if gamma < 1e-6 else (1.0 - math.cos(gamma)) / gamma**2
    f2 = 1.0 if gamma < 1e-6 else math.sin(gamma) / gamma
    return np.array([length * dx * f1 / d, length * dy * f1 / d, arm.base_depth_m + length * f2])


class ArenaScene:
    """Scene nodes of one viser server; `update(snapshot)` moves them."""

    def __init__(
        self,
        server: viser.ViserServer,
        wind: str | None,
        arena: Arena,
        params: VehicleParams | None = None,
        wind_map: WindMap | None = None,
    ) -> None:
        scene = server.scene
        self.arena, self.params = arena, params
        self._mass_shown: tuple[float, float] | None = None
        length, half_width = arena.limits.length_m, arena.limits.lateral_limit_m
        scene.set_up_direction("+z")
        # Behind and above the releaser, looking down the arena between the limit walls (not
        # through one: a translucent wall tints what is behind it).
        server.initial_camera.position = (-3.0, 0.0, 3.2)
        server.initial_camera.look_at = (3.0, 0.0, 0.9)
        server.initial_camera.up = (0.0, 0.0, 1.0)
        scene.add_grid(
            "/arena/floor", width=length, height=2 * half_width, cell_size=0.5,
            position=(length / 2, 0.0, 0.0), plane_color=(235, 235, 225),
            plane_opacity=0.6, cell_color=(150, 150, 150), section_color=(90, 90, 90),
        )  # fmt: skip
        self._add_limits(scene, length, half_width, arena.limits.ceiling_m)
        self._add_reference(scene, length, arena.release.altitude_m)
        self._scene = scene
        self._fan_nodes: list = []
        self.fans: tuple[DrawnFan, ...] = ()
        """The fans drawn."""
        self._draw_fans(named_fans(wind, arena))
        self._add_vehicle(scene)
        self.truth = scene.add_icosphere("/truth", radius=0.04, color=TRUTH, visible=False)
        self.trail = scene.add_line_segments(
            "/trail", points=np.zeros((1, 2, 3)), colors=TRAIL, thickness=0.015, visible=False
        )
        self.plan = scene.add_line_segments(
            "/plan", points=np.zeros((1, 2, 3)), colors=PLAN, thickness=0.05, visible=False
        )
        self.plan_end = scene.add_icosphere("/plan_end", radius=0.04, color=PLAN, visible=False)
        self.plan_floor = scene.add_line_segments(
            "/plan_floor", points=np.zeros((1, 2, 3)), colors=PLAN, thickness=0.03, visible=False
        )
        self.wind_hat = scene.add_arrows(
            "/wind/estimate", points=np.zeros((1, 2, 3)), colors=ESTIMATE, shaft_radius=0.012,
            head_radius=0.03, head_length=0.06, visible=False,
        )  # fmt: skip
        self.wind_true = scene.add_arrows(
            "/wind/truth", points=np.zeros((1, 2, 3)), colors=TRUTH, shaft_radius=0.012,
            head_radius=0.03, head_length=0.06, visible=False,
        )  # fmt: skip
        self.wind_map_arrows = None
        if wind_map is not None:
            map_at, map_wind = wind_map.arrows(MAP_SPACING_M)
            if len(map_at):
                pts = (_C @ map_at.T).T
                flat = np.array([_horizontal(w) for w in map_wind])
                self.wind_map_arrows = scene.add_arrows(
                    "/wind/map", points=_arrows(pts, flat), colors=MAP, shaft_radius=0.01,
                    head_radius=0.025, head_length=0.05,
                )  # fmt: skip
        self._trail_count = -1
        self._updates = 0
        self._plan_shown: tuple = ()
        self._wind_at: list[np.ndarray] = []
        self._wind_hat: list[np.ndarray] = []
        self._wind_true: list[np.ndarray | None] = []
        self._flight_t = math.inf
        self._track: tuple[int, WindSample | None] = (0, None)
        """The replay's wind track taken so far: its length and its first sample."""
        self.wind_samples = 0

    # -- static parts ----------------------------------------------------------------------------
    @staticmethod
    def _add_limits(scene: viser.SceneApi, length: float, y: float, ceiling: float) -> None:
        """The lateral limits |y| (the abort rule) as translucent walls, the end as a line."""
        height = min(ceiling, 3.0)
        for side, sign in (("left", 1.0), ("right", -1.0)):
            scene.add_box(
                f"/arena/limit_{side}", color=(220, 60, 60), dimensions=(length, 0.01, height),
                position=(length / 2, sign * y, height / 2), opacity=0.15, side="double",
                cast_shadow=False, receive_shadow=False,
            )  # fmt: skip
        end = np.array([[[length, -y, 0.0], [length, y, 0.0]]])
        scene.add_line_segments("/arena/end", end, colors=(200, 40, 40), thickness=0.02)
        scene.add_label("/arena/limit_left/label", f"|y| = {y:g} m", position=(0, 0, height / 2))

    @staticmethod
    def _add_reference(scene: viser.SceneApi, length: float, altitude: float) -> None:
        """y = 0 at the target altitude, dashed (0.2 m on, 0.1 m off), and its floor shadow."""
        starts = np.arange(0.0, length, 0.3)
        dashes = np.array([[[x, 0.0, altitude], [min(x + 0.2, length), 0.0, altitude]]
                           for x in starts])  # fmt: skip
        scene.add_line_segments("/arena/reference", dashes, colors=(20, 20, 20), thickness=0.012)
        floor = np.array([[[0.0, 0.0, 0.002], [length, 0.0, 0.002]]])
        scene.add_line_segments("/arena/reference_floor", floor, colors=(90, 90, 90),
                                thickness=0.01)  # fmt: skip

    def _draw_fans(self, fans: tuple[DrawnFan, ...]) -> None:
        """Each fan and the outline of its jet region, in place of those drawn before."""
        for node in self._fan_nodes:
            node.remove()
        self._fan_nodes = []
        self.fans = fans
        limits = self.arena.limits
        for i, fan in enumerate(fans):
            self._add_fan(f"/arena/fan{i}", fan, limits.length_m, limits.lateral_limit_m)

    def _add_fan(self, name: str, fan: DrawnFan, length: float, half_width: float) -> None:
        """The fan and the outline of its jet region: the plane jet's half-width widening
        downstream (the emulator's model: `outlet_half_width_m` at the outlet, `spread_rate`
        m per m), its slot height, up to the arena's far side."""
        scene = self._scene
        p = zup_from_ned(fan.position_ned_m)
        d = zup_from_ned((*fan.direction_ned, 0.0))
        d /= np.linalg.norm(d) or 1.0
        height = fan.slot_height_m
        self._fan_nodes.append(scene.add_box(
            name, color=(90, 90, 200), dimensions=(0.25, 0.25, height), position=tuple(p),
        ))  # fmt: skip
        # The label is the box's child: removed with it.
        scene.add_label(f"{name}/label", f"fan ({fan.label})", position=(0.0, 0.0, 0.6 * height))
        reach = length if abs(d[0]) > 0.5 else 2 * half_width
        side = np.array([-d[1], d[0], 0.0])
        up = np.array([0.0, 0.0, height / 2])
        ribs = np.arange(0.0, reach + 1e-9, 0.5)
        w0, spread = fan.outlet_half_width_m, fan.spread_rate
        corners = [  # (n, 4, 3): each rib's four corners
            [p + d * a + sign * side * (w0 + spread * a) + vert * up
             for sign, vert in ((1, 1), (-1, 1), (-1, -1), (1, -1))]
            for a in ribs
        ]  # fmt: skip
        c = np.array(corners)
        edges = [np.stack([c[i, k], c[i, (k + 1) % 4]]) for i in range(len(ribs)) for k in range(4)]
        edges += [np.stack([c[i, k], c[i + 1, k]]) for i in range(len(ribs) - 1) for k in range(4)]
        # Outlines, not translucent boxes: a translucent box hides the lines inside it (the trail
        # and the plan fly through the jet) where the browser draws it first.
        self._fan_nodes.append(
            scene.add_line_segments(
                f"{name}_jet", np.array(edges), colors=(120, 150, 230), thickness=0.008
            )  # fmt: skip
        )

    def _add_vehicle(self, scene: viser.SceneApi) -> None:
        """Hidden until the first pose. Body FLU under /blimp (display frame)."""
        arm = None if self.params is None else self.params.arm
        depth = 0.28 if arm is None else arm.base_depth_m
        self.blimp = scene.add_frame("/blimp", axes_length=0.3, axes_radius=0.008, visible=False)
        scene.add_icosphere(
            "/blimp/envelope", radius=1.0, scale=(0.42, 0.24, 0.22), color=(150, 170, 200),
            opacity=0.4, subdivisions=3,
        )  # fmt: skip
        scene.add_box("/blimp/gondola", color=(70, 70, 80), dimensions=(0.10, 0.05, 0.03),
                      position=(0.0, 0.0, -depth))  # fmt: skip
        scene.add_cylinder(
            "/blimp/propeller", radius=0.05, height=0.005, color=(40, 40, 40),
            position=(0.06, 0.0, -depth),
            wxyz=tuple(tf.SO3.from_y_radians(math.pi / 2).wxyz),
        )  # fmt: skip
        self.backbone = scene.add_line_segments(
            "/blimp/backbone", points=np.zeros((1, 2, 3)), colors=(90, 90, 90), thickness=0.008
        )
        self.mass = scene.add_icosphere("/blimp/mass", radius=0.025, color=(240, 200, 0))
        self._place_mass(0.0, 0.0)

    def _place_mass(self, dx_mm: float, dy_mm: float) -> None:
        if self._mass_shown == (round(dx_mm, 1), round(dy_mm, 1)):
            return
        self._mass_shown = (round(dx_mm, 1), round(dy_mm, 1))
        arm = None if self.params is None else self.params.arm
        base = np.array([0.0, 0.0, 0.28 if arm is None else arm.base_depth_m])
        tip = mass_position_frd_m(self.params, dx_mm, dy_mm)
        self.backbone.points = np.array([[_C @ base, _C @ tip]])
        self.mass.position = tuple(_C @ tip)

    # -- each update -----------------------------------------------------------------------------
    def update(self, snap: StationSnapshot) -> None:
        if snap.fans is not None and snap.fans != self.fans:
            self._draw_fans(snap.fans)
        if snap.pose_ned is not None:
            p = snap.pose_ned
            self.blimp.position = tuple(zup_from_ned(p[P_NED]))
            self.blimp.wxyz = tuple(wxyz_from_euler_ned(*p[EULER]))
            self.blimp.visible = True
        elif snap.trail_count == 0:  # before the first pose (a replay seeking back there)
            self.blimp.visible = self.truth.visible = False
        if snap.applied is not None:
            self._place_mass(snap.applied[1], snap.applied[2])
        if snap.truth_p_ned_m is not None and snap.pose_ned is not None:
            self.truth.position = tuple(zup_from_ned(snap.truth_p_ned_m))
            self.truth.visible = True
        trail = snap.trail_ned_m
        # At most every TRAIL_EVERY-th update: 800 points a redraw are the page's heaviest
        # geometry, and the trail needs no 15 Hz (the vehicle itself moves every update).
        self._updates += 1
        due = self._updates % TRAIL_EVERY == 0 or self._trail_count < 0
        if len(trail) >= 2 and snap.trail_count != self._trail_count and due:
            pts = (_C @ np.asarray(trail, dtype=float).T).T
            self.trail.points = np.stack([pts[:-1], pts[1:]], axis=1)
            self.trail.visible = True
            self._trail_count = snap.trail_count
        self._update_plan(snap)
        self._update_wind_map(snap)

    def _update_plan(self, snap: StationSnapshot) -> None:
        plan = snap.plan_ned_m
        if plan == self._plan_shown:
            return
        self._plan_shown = plan
        if len(plan) < 2:
            self.plan.visible = self.plan_floor.visible = self.plan_end.visible = False
            return
        pts = (_C @ np.asarray(plan, dtype=float).T).T
        self.plan.points = np.stack([pts[:-1], pts[1:]], axis=1)
        self.plan_end.position = tuple(pts[-1])
        pts[:, 2] = 0.004  # its shadow on the floor: the path ahead starts inside the envelope
        self.plan_floor.points = np.stack([pts[:-1], pts[1:]], axis=1)
        self.plan.visible = self.plan_floor.visible = self.plan_end.visible = True

    def _update_wind_map(self, snap: StationSnapshot) -> None:
        """A sample every WIND_SPACING_M flown while FLYING; a new flight starts a new map."""
        if snap.wind_track is not None:
            self._wind_from_track(snap.wind_track)
            return
        flight_t = snap.flight_t_s
        if flight_t is not None and flight_t < self._flight_t - 1e-6 and self._wind_at:
            self._clear_wind_map()
        self._flight_t = math.inf if flight_t is None else flight_t
        wind = snap.wind_hat_ned_mps
        if snap.state != "FLYING" or snap.pose_ned is None or wind is None:
            return
        if not all(math.isfinite(v) for v in wind):
            return
        if self._add_wind(snap.pose_ned[P_NED], wind, snap.wind_true_ned_mps):
            self._draw_wind_map()

    def _wind_from_track(self, track: tuple[WindSample, ...]) -> None:
        """The map of a track given whole (a replay): the samples new since the last update
        (playing on), or all of them again when it is another track or a shorter one (a seek
        back, another flight), through the same spacing as the live map."""
        taken, first = self._track
        if len(track) < taken or (track and taken and track[0] != first):
            taken = 0
        if taken == 0 and self._wind_at:
            self._clear_wind_map()
        added = False
        for sample in track[taken:]:
            wind = sample.wind_hat_ned_mps
            if all(math.isfinite(v) for v in (*wind, *sample.p_ned_m)):
                added = self._add_wind(sample.p_ned_m, wind, sample.wind_true_ned_mps) or added
        self._track = (len(track), track[0] if track else None)
        if added:
            self._draw_wind_map()

    def _clear_wind_map(self) -> None:
        self._wind_at, self._wind_hat, self._wind_true = [], [], []
        self.wind_hat.visible = self.wind_true.visible = False

    def _add_wind(
        self, p_ned: tuple[float, ...], wind: tuple[float, float, float],
        truth: tuple[float, float, float] | None,
    ) -> bool:  # fmt: skip
        """Take a sample WIND_SPACING_M from the last one; whether it was taken."""
        here = zup_from_ned(p_ned)
        if self._wind_at and np.linalg.norm(here - self._wind_at[-1]) < WIND_SPACING_M:
            return False
        self._wind_at.append(here)
        self._wind_hat.append(_horizontal(wind))
        self._wind_true.append(None if truth is None else _horizontal(truth))
        del self._wind_at[:-WIND_SAMPLES], self._wind_hat[:-WIND_SAMPLES]
        del self._wind_true[:-WIND_SAMPLES]
        self.wind_samples += 1
        return True

    def _draw_wind_map(self) -> None:
        at = np.array(self._wind_at)
        self.wind_hat.points = _arrows(at, np.array(self._wind_hat))
        self.wind_hat.visible = True
        known = [i for i, w in enumerate(self._wind_true) if w is not None]
        if known:
            # Beside the estimate: 5 cm under it, so the two arrows can be told apart.
            side = at[known] + np.array([0.0, 0.0, -0.05])
            self.wind_true.points = _arrows(side, np.array([self._wind_true[i] for i in known]))
            self.wind_true.visible = True


def fans_markdown(fans: tuple[DrawnFan, ...]) -> str:
    """The fans drawn, in words (under the scene's legend)."""
    if not fans:
        return "**Fans:** none in this wind"
    where = [f"{f.label} at x {f.position_ned_m[0]:.1f} m, y {f.position_ned_m[1]:+.1f} m"
             for f in fans]  # fmt: skip
    return "**Fans:** " + "; ".join(where)


def named_fans(wind: str | None, arena: Arena) -> tuple[DrawnFan, ...]:
    """The fan a headwind-* or crosswind-* scenario blows from, where the arena puts it (the
    scene's fans until a snapshot names them)."""
    sites = {"headwind": arena.fans.headwind, "crosswind": arena.fans.crosswind}
    kind = (wind or "").split("-", 1)[0]
    if kind not in sites:
        return ()
    fan = sites[kind]
    return (DrawnFan(fan.position_ned_m, fan.direction, wind or kind),)


def _horizontal(wind_ned: tuple[float, float, float] | np.ndarray) -> np.ndarray:
    v = zup_from_ned(wind_ned)
    v[2] = 0.0
    return v


def _arrows(at: np.ndarray, wind: np.ndarray) -> np.ndarray:
    """(n, 2, 3) arrows from each point along its wind, ARROW_M_PER_MPS m per m/s."""
    return np.stack([at, at + ARROW_M_PER_MPS * wind], axis=1)
