"""Every message between the station and the vehicle, with its id and binary layout declared once.

Each class is a frozen dataclass; the field helpers (`f32()`, `u32()`, `enum_u8(...)`) give the
little-endian wire type, and the declaration order is the byte order of the payload. Units are in
the field names. The codec (`codec.py`), the C header (`gen_c.py`) and the golden vectors
(`gen_vectors.py`) are all derived from these definitions; `schema.py` hashes them so that a peer
built from different definitions fails the CRC.

Direction: station -> device: Hello, Heartbeat, Setpoint, Arm, Disarm, Release, Abort, ResetAbort.
Device -> station: Identity, Heartbeat, Telemetry, Ack, Nack.
"""

from __future__ import annotations

import enum

from firmware_protocol.wire import (
    REGISTRY,
    MessageSpec,
    array_u16,
    enum_u8,
    f32,
    message,
    u8,
    u16,
    u32,
    u64,
)

# A Telemetry age field holds this when the event never happened (or is older than 65.534 s).
AGE_UNKNOWN_MS = 0xFFFF


class DeviceState(enum.IntEnum):
    """The device's arming state machine."""

    DISARMED = 0
    ARMED = 1
    RELEASED = 2  # the releaser fired: the vehicle is flying
    ABORTED = 3  # latched until ResetAbort while disarmed


class WatchdogState(enum.IntEnum):
    """Why the device is (or is not) overriding the station's setpoint."""

    OK = 0
    SETPOINT_TIMEOUT = 1  # no valid setpoint within its validity: mass neutral, thrust cut
    LINK_LOST = 2  # no station heartbeat for 1 s: failsafe (thrust 0, disarmed)


class NackReason(enum.IntEnum):
    """Why the device refused a command (carried by Nack)."""

    NOT_ARMED = 1
    NO_HEARTBEAT = 2
    ABORTED = 3
    BAD_STATE = 4
    OUT_OF_RANGE = 5
    UNKNOWN_COMMAND = 6
    LOW_BATTERY = 7


class Capability(enum.IntFlag):
    """Bits of Identity.capabilities: what this device has."""

    MOVING_MASS_X = 1 << 0
    MOVING_MASS_Y = 1 << 1
    SINGLE_THRUSTER = 1 << 2
    TWIN_THRUSTER = 1 << 3
    RELEASER = 1 << 4
    IMU = 1 << 5
    BATTERY_MONITOR = 1 << 6
    SIGNING = 1 << 7  # the device has a key and rejects unsigned frames
    EMULATED = 1 << 8  # sim_device, not hardware


class Reject(enum.IntEnum):
    """Why the decoder refused a frame. Values 1..N; Telemetry.rejected_counts[value - 1]."""

    BAD_MAGIC = 1
    BAD_VERSION = 2
    UNKNOWN_MESSAGE = 3
    TOO_SHORT = 4
    TOO_LONG = 5
    LENGTH_MISMATCH = 6
    CRC_MISMATCH = 7
    UNSIGNED = 8
    BAD_TAG = 9
    REPLAY = 10
    BAD_PAYLOAD = 11
    BAD_FLAGS = 12
    REFLECTED = 13  # carries the receiver's own sender id: our own frame echoed back
    TOO_MANY_SENDERS = 14  # a new sender while the receiver's replay table is full


ENUMS: tuple[type[enum.IntEnum] | type[enum.IntFlag], ...] = (
    DeviceState,
    WatchdogState,
    NackReason,
    Capability,
    Reject,
)


# ---- station -> device ------------------------------------------------------------------------


@message(0x01)
class Hello:
    """Identity request; the device answers with Identity echoing `nonce` (proves it is fresh)."""

    nonce: int = u32(default=0, doc="random per request; 0 = none")


@message(0x02)
class Heartbeat:
    """Sent by both sides at 10 Hz; the sender's own time is the header's timestamp_us."""

    echo_sequence: int = u32(
        default=0, doc="header sequence of the last Heartbeat heard from the peer"
    )
    echo_timestamp_us: int = u64(
        default=0, doc="header timestamp_us of that Heartbeat (peer's clock)"
    )
    echo_delay_us: int = u32(
        default=0, doc="time between receiving that Heartbeat and sending this one"
    )


@message(0x03)
class Setpoint:
    """Actuator command; the device applies it for at most valid_for_ms (capped at 250 ms)."""

    thrust_gf: float = f32(doc="propeller thrust, gram-force")
    delta_x_mm: float = f32(doc="moving-mass displacement along body x, mm (+ forward)")
    delta_y_mm: float = f32(doc="moving-mass displacement along body y, mm (+ right)")
    valid_for_ms: int = u16(doc="how long after receipt the device may keep applying it")


@message(0x10)
class Arm:
    """DISARMED -> ARMED. Refused without a live station heartbeat, or while ABORTED."""


@message(0x11)
class Disarm:
    """ARMED or RELEASED -> DISARMED: thrust 0, moving mass neutral."""


@message(0x12)
class Release:
    """ARMED -> RELEASED: fire the electromagnetic releaser."""


@message(0x13)
class Abort:
    """Any state -> ABORTED: thrust 0, mass neutral; latched until ResetAbort."""


@message(0x14)
class ResetAbort:
    """ABORTED -> DISARMED (the actuators are already off, so the latch clears disarmed)."""


# ---- device -> station ------------------------------------------------------------------------


@message(0x20)
class Identity:
    """Answer to Hello, and sent once at boot (hello_nonce 0). A new boot_id means a reboot."""

    device_id: int = u32(doc="vehicle serial number")
    firmware_version: int = u32(doc="(major << 16) | (minor << 8) | patch, see pack_version")
    protocol_version: int = u8(doc="PROTOCOL_VERSION the firmware was built with")
    capabilities: int = u32(doc="Capability bits")
    boot_id: int = u32(doc="random at every boot")
    hello_nonce: int = u32(default=0, doc="nonce of the Hello this answers (0 at boot)")


@message(0x21)
class Telemetry:
    """Device state at 50 Hz: state machine, applied actuators, battery, IMU, watchdog, link."""

    state: DeviceState = enum_u8(DeviceState, doc="DeviceState")
    watchdog: WatchdogState = enum_u8(WatchdogState, doc="WatchdogState: why output is overridden")
    thrust_gf: float = f32(doc="thrust applied now (after watchdog and limits), gram-force")
    delta_x_mm: float = f32(doc="moving-mass x applied now, mm")
    delta_y_mm: float = f32(doc="moving-mass y applied now, mm")
    battery_v: float = f32(doc="battery voltage, V")
    roll_rad: float = f32(doc="IMU attitude, ZYX Euler of body (x fwd, y right, z down), rad")
    pitch_rad: float = f32(doc="IMU pitch, rad")
    yaw_rad: float = f32(doc="IMU yaw (its own reference, not mocap), rad")
    p_radps: float = f32(doc="body rate about x, rad/s")
    q_radps: float = f32(doc="body rate about y, rad/s")
    r_radps: float = f32(doc="body rate about z, rad/s")
    last_setpoint_seq: int = u32(doc="header sequence of the last accepted Setpoint")
    setpoint_age_ms: int = u16(
        default=AGE_UNKNOWN_MS, doc="since that Setpoint arrived (65535 = never)"
    )
    heartbeat_age_ms: int = u16(
        default=AGE_UNKNOWN_MS, doc="since the last station Heartbeat (65535 = never)"
    )
    rejected_counts: tuple[int, ...] = array_u16(
        len(Reject),
        default=(0,) * len(Reject),
        doc="frames rejected since boot by Reject value - 1 (wraps)",
    )

    def rejected(self, reason: Reject) -> int:
        """How many frames the device rejected for `reason`."""
        return self.rejected_counts[reason.value - 1]

    def rejected_by_reason(self) -> dict[str, int]:
        return {reason.name: self.rejected(reason) for reason in Reject}


@message(0x22)
class Ack:
    """The command was carried out (or the device was already in the state it asks for)."""

    command_msg_id: int = u8(doc="message id of the command")
    command_seq: int = u32(doc="header sequence of the command frame")


@message(0x23)
class Nack:
    """The command was refused, and why."""

    command_msg_id: int = u8(doc="message id of the command")
    command_seq: int = u32(doc="header sequence of the command frame")
    reason: NackReason = enum_u8(NackReason, doc="NackReason")


# Discrete commands: the device answers each with Ack or Nack (Hello is answered with Identity).
COMMANDS: tuple[type, ...] = (Arm, Disarm, Release, Abort, ResetAbort)
STATION_TO_DEVICE: tuple[type, ...] = (Hello, Heartbeat, Setpoint, *COMMANDS)
DEVICE_TO_STATION: tuple[type, ...] = (Identity, Heartbeat, Telemetry, Ack, Nack)

MESSAGES: dict[int, MessageSpec] = dict(sorted(REGISTRY.items()))
BY_NAME: dict[str, MessageSpec] = {spec.name: spec for spec in MESSAGES.values()}


def spec_of(message_or_class: object) -> MessageSpec:
    """The MessageSpec of a message instance or class (TypeError when it is not a message)."""
    spec = getattr(message_or_class, "SPEC", None)
    if not isinstance(spec, MessageSpec):
        raise TypeError(f"{message_or_class!r} is not a firmware_protocol message")
    return spec


def pack_version(major: int, minor: int, patch: int) -> int:
    """Identity.firmware_version from its parts (each 0..255)."""
    for part in (major, minor, patch):
        if not 0 <= part <= 255:
            raise ValueError(f"version part {part} outside 0..255")
    return (major << 16) | (minor << 8) | patch


def version_text(firmware_version: int) -> str:
    return (
        f"{firmware_version >> 16 & 0xFF}.{firmware_version >> 8 & 0xFF}.{firmware_version & 0xFF}"
    )
