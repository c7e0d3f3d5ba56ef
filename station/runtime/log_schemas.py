"""The JSON Schemas of the flight log's own channels (station/runtime/flight_log.py).

Each channel's MCAP schema names its record's fields with their units and frames, so a reader
(Foxglove's Plot panel, `mcap` scripts, a validator) knows what `x[6]` is without this source.
Standard JSON Schema (2020-12). Every number may be null: the log writes NaN and infinity as null
(station/common/jsonable.py), as on an estimator's failed step. /telemetry takes its fields from
the protocol's own message definitions (firmware_protocol/messages.py: every device frame is
logged with its type's name), /truth its keys from the ground-truth datagram's
(firmware_protocol/truth_wire.py), so the schemas follow the wire when it changes.
"""

from __future__ import annotations

from typing import Any

from firmware_protocol import truth_wire
from firmware_protocol.messages import MESSAGES

DRAFT = "https://json-schema.org/draft/2020-12/schema"
NUM = {"type": ["number", "null"]}
INT = {"type": "integer"}

STATE_FIELDS = {
    "p_ned_m": "position of the centre of buoyancy, NED (x along the arena, y right, z down), m",
    "euler_rad": "roll, pitch, yaw (ZYX, body FRD relative to NED), rad",
    "v_body_mps": "velocity over ground in the body frame (FRD: u forward, v right, w down), m/s",
    "omega_body_radps": "angular rate in the body frame (p, q, r), rad/s",
}
"""The named slices of the 12-state x (firmware_protocol/state.py), as the records name them."""


def num(description: str) -> dict[str, Any]:
    return {**NUM, "description": description}


def vector(n: int, description: str, nullable: bool = False) -> dict[str, Any]:
    kinds = ["array", "null"] if nullable else "array"
    return {"type": kinds, "items": NUM, "minItems": n, "maxItems": n,
            "description": description}  # fmt: skip


def _record(
    title: str, description: str, properties: dict[str, Any], required: list[str]
) -> dict[str, Any]:
    return {"$schema": DRAFT, "title": title, "description": description, "type": "object",
            "properties": properties, "required": required}  # fmt: skip


T_S = num("station time of the record, s since the station started (lockstep: flight time)")


def _mocap() -> dict[str, Any]:
    props = {
        "t_s": T_S,
        "frame_number": {**INT, "description": "the mocap system's frame number"},
        "capture_time_s": num("when the mocap system captured the frame, its clock, s"),
        "receive_time_s": num("when the station received it, monotonic clock, s"),
        "position_zup_m": vector(3, "position as the mocap system gives it, z up, m"),
        "quaternion_xyzw": vector(4, "attitude as the mocap system gives it (x, y, z, w)"),
        "pose_ned": vector(6, "[p_ned_m (3), euler_rad (3)]: the pose in NED", nullable=True),
        "p_ned_m": vector(3, STATE_FIELDS["p_ned_m"]),
        "euler_rad": vector(3, STATE_FIELDS["euler_rad"]),
    }
    required = ["t_s", "frame_number", "position_zup_m", "quaternion_xyzw", "pose_ned"]
    return _record("rgblimp.Mocap", "every motion-capture pose received", props, required)


def _estimate() -> dict[str, Any]:
    props = {
        "t_s": T_S,
        "x": vector(12, "x̂: p_ned_m, euler_rad, v_body_mps, omega_body_radps (named beside)"),
        **{name: vector(3, text) for name, text in STATE_FIELDS.items()},
        "wind_ned_mps": vector(3, "the estimated wind v̂_w, NED, m/s"),
        "status": {"type": "string", "description": "the estimator's solver status"},
        "solve_time_ms": num("the estimator's solve time, ms"),
    }
    required = ["t_s", "x", *STATE_FIELDS, "wind_ned_mps", "status", "solve_time_ms"]
    return _record("rgblimp.Estimate", "the estimator's output at each tick", props, required)


def _command() -> dict[str, Any]:
    phases = ["armed", "takeoff", "control", "ended", "aborted"]
    props = {
        "t_s": T_S,
        "phase": {"type": "string", "enum": phases, "description": "the flight core's phase"},
        "t_flight_s": num("time since the release, s"),
        "proposal": vector(3, "the controller's proposal before the supervisor, SI:"
                              " [thrust N, moving mass δx m, δy m]"),
        "veto": {"type": "string", "description": "the supervisor's veto, in words ('': none)"},
        "controller_status": {"type": "string", "description": "the controller's solver status"
                              " ('ok', 'ok (restarted at full thrust)', a failure in words)"},
        "thrust_gf": num("the thrust sent, gram-force"),
        "delta_x_mm": num("the moving mass's x sent (body forward), mm"),
        "delta_y_mm": num("the moving mass's y sent (body right), mm"),
    }  # fmt: skip
    return _record("rgblimp.Command", "every setpoint sent, as the wire carries it", props,
                   ["t_s", "phase", "thrust_gf", "delta_x_mm", "delta_y_mm"])  # fmt: skip


def _telemetry() -> dict[str, Any]:
    props: dict[str, Any] = {
        "t_s": T_S,
        "type": {"type": "string", "enum": sorted(s.name for s in MESSAGES.values()),
                 "description": "the device frame's message type (its fields follow)"},
    }  # fmt: skip
    for spec in MESSAGES.values():
        for f in spec.fields:
            kind: dict[str, Any] = NUM if f.code in "fd" else INT
            field = kind if f.count == 1 else {"type": "array", "items": kind}
            doc = f.doc + (f" ({f.enum.__name__})" if f.enum is not None else "")
            props.setdefault(f.name, {**field, "description": f"{spec.name}: {doc}"})
    return _record("rgblimp.DeviceFrame", "every frame the device sent", props, ["t_s", "type"])


def _truth() -> dict[str, Any]:
    vectors = {"p_ned_m": 3, "euler_rad": 3, "v_body_mps": 3, "omega_body_radps": 3,
               "wind_ned_mps": 3, "output": 3}  # fmt: skip
    texts = {
        **STATE_FIELDS,
        "wind_ned_mps": "the true wind at the vehicle, NED, m/s",
        "output": "[thrust_gf, delta_x_mm, delta_y_mm] the firmware drives (before the lag)",
    }
    kinds: dict[str, Any] = {
        "t_s": num("the emulator's time, s"),
        "uptime_us": {**INT, "description": "device uptime, µs"},
        "boot_id": {**INT, "description": "the device's boot id"},
        "thrust_gf": num("thrust after the actuator lag, gf"),
        "delta_x_mm": num("moving mass x after the lag, mm"),
        "delta_y_mm": num("moving mass y after the lag, mm"),
        "held": {"type": "boolean", "description": "in the releaser, or landed"},
        "state": {"type": "string", "description": "the device's DeviceState"},
        "watchdog": {"type": "string", "description": "the device's WatchdogState"},
        "setpoint_rx_us": {"type": ["integer", "null"], "description": "uptime at the last"
                           " accepted Setpoint (null: none this boot)"},
        "heartbeat_rx_us": {"type": ["integer", "null"], "description": "uptime at the last"
                            " station Heartbeat (null: none this boot)"},
    }  # fmt: skip
    props = {
        key: vector(vectors[key], texts[key]) if key in vectors else kinds[key]
        for key in truth_wire.KEYS
    }
    props["received_t_s"] = num("when the station received it (real time only), station s")
    # The lockstep shell's truth has the physics only (no device fields, no received_t_s).
    required = ["t_s", *vectors.keys() - {"output"}, "thrust_gf", "delta_x_mm", "delta_y_mm"]
    return _record("rgblimp.Truth", "the emulator's ground truth", props, sorted(required))


def _events() -> dict[str, Any]:
    props = {"t_s": T_S, "text": {"type": "string", "description": "what happened, in words"}}
    return _record("rgblimp.Event", "state changes, refusals, Nacks, vetoes", props,
                   ["t_s", "text"])  # fmt: skip


def record_schemas() -> dict[str, dict[str, Any]]:
    """Each station topic's JSON Schema (the keys are station.common.log_reader.TOPICS)."""
    return {"/mocap": _mocap(), "/estimate": _estimate(), "/command": _command(),
            "/telemetry": _telemetry(), "/truth": _truth(), "/events": _events()}  # fmt: skip
