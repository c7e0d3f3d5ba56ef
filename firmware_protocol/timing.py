"""The timing rules both ends follow (FIRMWARE.md explains them; the C header gets them too).

Periods are what the sender aims for; timeouts are what the receiver enforces on its own clock.
Rates: Heartbeat 10 Hz both ways, Setpoint 40 Hz, Telemetry 50 Hz (a test checks that every
"N Hz" the docs, the C header and the message docstrings state agrees with these periods).
"""

from __future__ import annotations

STATION_HEARTBEAT_PERIOD_MS = 100  # station -> device Heartbeat, 10 Hz
DEVICE_HEARTBEAT_PERIOD_MS = 100  # device -> station Heartbeat, 10 Hz
SETPOINT_PERIOD_MS = 25  # station -> device Setpoint, 40 Hz (the control rate)
TELEMETRY_PERIOD_MS = 20  # device -> station Telemetry, 50 Hz
SETPOINT_TIMEOUT_MS = 250  # longest a Setpoint is applied: then thrust 0, mass neutral
LINK_LOST_MS = 1000  # no station Heartbeat for this long: failsafe, disarm, refuse Arm
COMMAND_RETRY_MS = 200  # station resends a command (as a new frame) without Ack/Nack by then
COMMAND_ATTEMPTS = 10  # ... at most this many times (2 s), then reported unanswered

TIMING: dict[str, int] = {
    "STATION_HEARTBEAT_PERIOD_MS": STATION_HEARTBEAT_PERIOD_MS,
    "DEVICE_HEARTBEAT_PERIOD_MS": DEVICE_HEARTBEAT_PERIOD_MS,
    "SETPOINT_PERIOD_MS": SETPOINT_PERIOD_MS,
    "TELEMETRY_PERIOD_MS": TELEMETRY_PERIOD_MS,
    "SETPOINT_TIMEOUT_MS": SETPOINT_TIMEOUT_MS,
    "LINK_LOST_MS": LINK_LOST_MS,
    "COMMAND_RETRY_MS": COMMAND_RETRY_MS,
    "COMMAND_ATTEMPTS": COMMAND_ATTEMPTS,
}
