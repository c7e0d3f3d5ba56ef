"""The flight log's view for Foxglove: its well-known schemas, derived from the station's records.

Foxglove's 3D panel draws `foxglove.FrameTransform` and `foxglove.SceneUpdate` messages with no
set-up, so the flight log (station/runtime/flight_log.py) writes them beside the station's own
records, JSON-encoded against the JSON Schemas Foxglove publishes (vendored in foxglove_schemas/,
from github foxglove/foxglove-sdk `schemas/jsonschema/`, MIT). Every message here is derived from a
record the log also holds in full, so these are a display: positions rounded to 0.1 mm,
rotations to 1e-6, and the plan and the wind arrows decimated (PLAN_PERIOD_S, ARROW_PERIOD_S).

Frames (Foxglove wants a right-handed frame with z up; the station works in NED):
- `world`: the display frame, z up: x along the arena (NED north), y to the left (NED −east),
  z up (NED −down); the root of the transform tree, so the 3D panel shows it by default.
- `arena_ned`: the station's NED arena frame (x along the arena, y the lateral offset to the
  right, z down), origin on the floor under the releaser; `world` → `arena_ned` is a rotation of
  180° about x (republished with the arena every STATIC_PERIOD_S, so a seek finds it). The arena,
  the plan and the wind arrows are drawn in it, in the station's own NED coordinates.
- `body`: the vehicle (FRD: x forward, y right, z down), `arena_ned` → `body` at every mocap
  pose (the measured pose, ZYX Euler as in MODEL.md).

Topics: /foxglove/tf (FrameTransform), /foxglove/arena (SceneUpdate: the floor outline with the
y = 0 line, the translucent walls at |y| = lateral limit, the release point, the fan sites as
arrows along their blowing direction), /foxglove/plan (SceneUpdate: the controller's predicted
path, a yellow line, kept 0.5 s unless replaced), /foxglove/wind (SceneUpdate: the MHE's wind
estimate as blue arrows along the path, one every ARROW_PERIOD_S of a flight, and the true wind in
magenta where the emulator publishes it; ARROW_M_PER_MPS long per m/s; all deleted when a new
flight starts).

Pure functions of the records and the log time: no clock, no file.
"""

from __future__ import annotations

import json
import math
from functools import cache
from importlib import resources
from typing import Any

import numpy as np

from firmware_protocol.state import EULER, P_NED
from station.params.arena import Arena

WORLD, ARENA, BODY = "world", "arena_ned", "body"
TF, ARENA_TOPIC, PLAN, WIND = "/foxglove/tf", "/foxglove/arena", "/foxglove/plan", "/foxglove/wind"
SCHEMA_OF = {
    TF: "foxglove.FrameTransform",
    ARENA_TOPIC: "foxglove.SceneUpdate",
    PLAN: "foxglove.SceneUpdate",
    WIND: "foxglove.SceneUpdate",
}
"""Each Foxglove topic's schema name (the file foxglove_schemas/<name after the dot>.json)."""

STATIC_PERIOD_S = 1.0
"""How often the arena and the world → arena_ned transform are written again (log time)."""
PLAN_PERIOD_S = 0.1
"""The plan at 10 Hz: enough to watch, a quarter of the bytes of every tick's."""
ARROW_PERIOD_S = 0.25
"""One wind arrow (estimate, and truth where known) every 0.25 s of flight."""
ARROW_M_PER_MPS = 1.0
"""Wind arrow length: 1 m per m/s (a 1 m/s crosswind is a quarter of the 4 m corridor)."""
NEW_FLIGHT_GAP_S = 1.0
"""Estimates resuming after this long without one start a new flight: its arrows start afresh."""

_NED_TO_WORLD = {"x": 1.0, "y": 0.0, "z": 0.0, "w": 0.0}  # 180° about x
_IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
_ZERO_DURATION = {"sec": 0, "nsec": 0}
WALL = {"r": 1.0, "g": 0.55, "b": 0.0, "a": 0.18}
FLOOR = {"r": 0.7, "g": 0.7, "b": 0.7, "a": 1.0}
FAN = {"r": 0.6, "g": 0.6, "b": 0.65, "a": 0.9}
PLAN_COLOUR = {"r": 1.0, "g": 0.85, "b": 0.0, "a": 1.0}
WIND_HAT = {"r": 0.15, "g": 0.45, "b": 1.0, "a": 0.9}
WIND_TRUE = {"r": 0.9, "g": 0.1, "b": 0.8, "a": 0.9}


@cache
def schema(name: str) -> dict[str, Any]:
    """The published JSON Schema of a Foxglove message (`foxglove.SceneUpdate`, ...)."""
    text = resources.files(__package__).joinpath(
        f"foxglove_schemas/{name.removeprefix('foxglove.')}.json"
    )
    return json.loads(text.read_text(encoding="utf-8"))


def stamp(log_time_ns: int) -> dict[str, int]:
    return {"sec": log_time_ns // 1_000_000_000, "nsec": log_time_ns % 1_000_000_000}


def _vec(v: Any, digits: int = 4) -> dict[str, float]:
    return {"x": round(float(v[0]), digits), "y": round(float(v[1]), digits),
            "z": round(float(v[2]), digits)}  # fmt: skip


def quaternion_zyx(roll: float, pitch: float, yaw: float) -> dict[str, float]:
    """The rotation body → NED of ZYX Euler angles (MODEL.md), as Foxglove's x, y, z, w."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    q = (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
         cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)  # fmt: skip
    return dict(zip("xyzw", (round(c, 6) for c in q), strict=True))


def _along(direction: Any) -> dict[str, float]:
    """The rotation taking +x onto `direction` (an arrow's orientation; NED, any length)."""
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    axis = np.cross([1.0, 0.0, 0.0], d)
    s, c = float(np.linalg.norm(axis)), float(d[0])
    if s < 1e-9:
        return dict(_IDENTITY) if c > 0 else {"x": 0.0, "y": 0.0, "z": 1.0, "w": 0.0}
    half = math.atan2(s, c) / 2
    axis = axis / s * math.sin(half)
    return {"x": round(float(axis[0]), 6), "y": round(float(axis[1]), 6),
            "z": round(float(axis[2]), 6), "w": round(math.cos(half), 6)}  # fmt: skip


def _pose(position: Any, orientation: dict[str, float] | None = None) -> dict[str, Any]:
    return {"position": _vec(position), "orientation": orientation or dict(_IDENTITY)}


def _entity(log_time_ns: int, entity_id: str, lifetime_s: float = 0.0, **shapes: Any) -> dict:
    """A SceneEntity in arena_ned with every field the schema requires."""
    entity: dict[str, Any] = {
        "timestamp": stamp(log_time_ns), "frame_id": ARENA, "id": entity_id,
        "lifetime": stamp(round(lifetime_s * 1e9)), "frame_locked": False, "metadata": [],
    }  # fmt: skip
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts"):
        entity[kind] = shapes.get(kind, [])
    entity["models"] = []
    return entity


def _line(points: Any, colour: dict[str, float], kind: int = 0, thickness: float = 0.02) -> dict:
    return {"type": kind, "pose": _pose((0, 0, 0)), "thickness": thickness,
            "scale_invariant": False, "points": [_vec(p) for p in points], "color": colour,
            "colors": [], "indices": []}  # fmt: skip


def _arrow(position: Any, vector: Any, colour: dict[str, float], length_m: float) -> dict:
    head = min(0.08, 0.4 * length_m)
    return {"pose": _pose(position, _along(vector)),
            "shaft_length": round(max(length_m - head, 0.0), 4), "shaft_diameter": 0.015,
            "head_length": round(head, 4), "head_diameter": 0.045, "color": colour}  # fmt: skip


def _text(position: Any, text: str) -> dict:
    return {"pose": _pose(position), "billboard": True, "font_size": 14.0,
            "scale_invariant": True, "color": FLOOR, "text": text}  # fmt: skip


def world_transform(log_time_ns: int) -> dict[str, Any]:
    """world (z up) → arena_ned: the module docstring's frames."""
    return {"timestamp": stamp(log_time_ns), "parent_frame_id": WORLD, "child_frame_id": ARENA,
            "translation": _vec((0, 0, 0)), "rotation": dict(_NED_TO_WORLD)}  # fmt: skip


def body_transform(log_time_ns: int, pose_ned: Any) -> dict[str, Any] | None:
    """arena_ned → body at a pose [p_ned_m (3), euler_rad (3)]; None for no (or a NaN) pose."""
    if pose_ned is None or not np.all(np.isfinite(np.asarray(pose_ned, dtype=float))):
        return None
    p, euler = pose_ned[P_NED], pose_ned[EULER]
    return {"timestamp": stamp(log_time_ns), "parent_frame_id": ARENA, "child_frame_id": BODY,
            "translation": _vec(p), "rotation": quaternion_zyx(*euler)}  # fmt: skip


def arena_scene(log_time_ns: int, arena: Arena) -> dict[str, Any]:
    """The arena of station/params/arena.py: floor outline and y = 0, walls, release, fans."""
    length, lateral = arena.limits.length_m, arena.limits.lateral_limit_m
    ceiling = arena.limits.ceiling_m
    outline = [(0, -lateral, 0), (length, -lateral, 0), (length, lateral, 0), (0, lateral, 0)]
    walls = [{"pose": _pose((length / 2, side * lateral, -ceiling / 2)),
              "size": _vec((length, 0.02, ceiling)), "color": WALL}
             for side in (-1, 1)]  # fmt: skip
    release = arena.release.position_ned_m
    fans = []
    texts = [_text(release, "release")]
    for name, fan in (("headwind", arena.fans.headwind), ("crosswind", arena.fans.crosswind)):
        direction = (*fan.direction, 0.0)
        fans.append(_arrow(fan.position_ned_m, direction, FAN, 0.5))
        texts.append(_text(fan.position_ned_m, f"{name} fan"))
    entities = [
        _entity(log_time_ns, "floor", lines=[_line(outline, FLOOR, kind=1),
                                             _line([(0, 0, 0), (length, 0, 0)], FLOOR)]),
        _entity(log_time_ns, "walls", cubes=walls),
        _entity(log_time_ns, "release", spheres=[{"pose": _pose(release),
                                                  "size": _vec((0.08, 0.08, 0.08)),
                                                  "color": FLOOR}]),
        _entity(log_time_ns, "fans", arrows=fans, texts=texts),
    ]  # fmt: skip
    return {"deletions": [], "entities": entities}


def plan_scene(log_time_ns: int, predicted_x: np.ndarray) -> dict[str, Any]:
    """The controller's predicted path (its states' positions) as a line, kept 0.5 s."""
    line = _line(np.asarray(predicted_x)[:, P_NED], PLAN_COLOUR, thickness=0.015)
    return {"deletions": [], "entities": [_entity(log_time_ns, "plan", 0.5, lines=[line])]}


class FoxgloveView:
    """Turns the station's records, as the log writes them, into the Foxglove messages above.

    `derive(topic, record, log_time_ns)` for each record written; `plan(...)` for each tick's
    predicted path. Both return (topic, message) pairs to write at the same log time. The
    decimation runs on the log's clock, so a lockstep flight's view is a function of its records.
    """

    def __init__(self, arena: Arena) -> None:
        self.arena = arena
        self._next_static_ns: int | None = None
        self._next_plan_ns = 0
        self._next_arrow_ns = {"hat": 0, "true": 0}
        self._arrows = 0
        self._last_estimate_ns: int | None = None

    def static(self, log_time_ns: int) -> list[tuple[str, dict[str, Any]]]:
        """The world transform and the arena, when due (at the first call, then every period)."""
        if self._next_static_ns is not None and log_time_ns < self._next_static_ns:
            return []
        self._next_static_ns = log_time_ns + round(STATIC_PERIOD_S * 1e9)
        arena = arena_scene(log_time_ns, self.arena)
        return [(TF, world_transform(log_time_ns)), (ARENA_TOPIC, arena)]

    def derive(
        self, topic: str, record: dict[str, Any], log_time_ns: int
    ) -> list[tuple[str, dict[str, Any]]]:
        out = self.static(log_time_ns)
        if topic == "/mocap":
            tf = body_transform(log_time_ns, record.get("pose_ned"))
            if tf is not None:
                out.append((TF, tf))
        elif topic == "/estimate":
            out += self._estimate_arrow(record, log_time_ns)
        elif topic == "/truth" and self._in_flight(log_time_ns):
            out += self._arrow("true", record["p_ned_m"], record["wind_ned_mps"], log_time_ns)
        return out

    def plan(self, predicted_x: np.ndarray | None, log_time_ns: int) -> list[tuple[str, dict]]:
        if predicted_x is None or log_time_ns < self._next_plan_ns:
            return []
        self._next_plan_ns = log_time_ns + round(PLAN_PERIOD_S * 1e9)
        return [(PLAN, plan_scene(log_time_ns, predicted_x))]

    def _in_flight(self, log_time_ns: int) -> bool:
        last = self._last_estimate_ns
        return last is not None and log_time_ns - last < 0.5e9

    def _estimate_arrow(self, record: dict[str, Any], log_time_ns: int) -> list[tuple[str, dict]]:
        out: list[tuple[str, dict[str, Any]]] = []
        last, self._last_estimate_ns = self._last_estimate_ns, log_time_ns
        if last is None or log_time_ns - last > NEW_FLIGHT_GAP_S * 1e9:
            deletion = {"timestamp": stamp(log_time_ns), "type": 1, "id": ""}
            out.append((WIND, {"deletions": [deletion], "entities": []}))
            self._next_arrow_ns = {"hat": 0, "true": 0}
        p_ned = np.asarray(record["x"], dtype=float)[P_NED]
        return out + self._arrow("hat", p_ned, record["wind_ned_mps"], log_time_ns)

    def _arrow(
        self, which: str, p_ned: Any, wind_ned_mps: Any, log_time_ns: int
    ) -> list[tuple[str, dict[str, Any]]]:
        wind = np.asarray(wind_ned_mps, dtype=float)
        speed = float(np.linalg.norm(wind))
        due = log_time_ns >= self._next_arrow_ns[which]
        if not due or not np.all(np.isfinite(p_ned)) or not speed > 1e-3:
            return []
        self._next_arrow_ns[which] = log_time_ns + round(ARROW_PERIOD_S * 1e9)
        self._arrows += 1
        colour = WIND_HAT if which == "hat" else WIND_TRUE
        arrow = _arrow(p_ned, wind, colour, ARROW_M_PER_MPS * speed)
        entity = _entity(log_time_ns, f"wind-{which}-{self._arrows}", arrows=[arrow])
        entity["metadata"] = [{"key": "wind_ned_mps", "value": json.dumps(_vec(wind, 3))}]
        return [(WIND, {"deletions": [], "entities": [entity]})]
