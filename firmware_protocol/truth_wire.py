"""The ground-truth datagram: what really happened, for tests that grade the station.

One JSON object (UTF-8) per datagram, published on its own link (never the device link) at each
emulator control tick by sim_device/emulator.py, read by the station (station/runtime/
pose_sources.py) for the dashboard and the flight log; defined once, here. Keys (SI units, NED world
frame, body FRD, as in MODEL.md):

    {"t_s": emulator time, "uptime_us": device uptime, "boot_id": int,
     "p_ned_m": [3], "euler_rad": [3], "v_body_mps": [3], "omega_body_radps": [3],
     "wind_ned_mps": [3] (true wind at the vehicle),
     "thrust_gf": actuator output, "delta_x_mm", "delta_y_mm" (after the actuator lag),
     "held": bool (still in the releaser, or landed), "state": DeviceState name,
     "watchdog": WatchdogState name,
     "output": [thrust_gf, delta_x_mm, delta_y_mm] the firmware drives (before the lag),
     "setpoint_rx_us", "heartbeat_rx_us": device uptime when the last accepted Setpoint and
     station Heartbeat arrived (null: none this boot)}

The last three time the device's failsafes on its own clock (docs/experiments.md, Fault matrix).
"""

from __future__ import annotations

import json
from typing import Any

KEYS = (
    "t_s",
    "uptime_us",
    "boot_id",
    "p_ned_m",
    "euler_rad",
    "v_body_mps",
    "omega_body_radps",
    "wind_ned_mps",
    "thrust_gf",
    "delta_x_mm",
    "delta_y_mm",
    "held",
    "state",
    "watchdog",
    "output",
    "setpoint_rx_us",
    "heartbeat_rx_us",
)


def encode(record: dict[str, Any]) -> bytes:
    missing = [key for key in KEYS if key not in record]
    if missing:
        raise ValueError(f"truth record lacks {', '.join(missing)}")
    return json.dumps({key: record[key] for key in KEYS}, separators=(",", ":")).encode()


def decode(data: bytes) -> dict[str, Any]:
    record = json.loads(data)
    if not isinstance(record, dict) or set(record) != set(KEYS):
        raise ValueError(f"not a truth record: {data[:80]!r}")
    return record
