"""The vehicle firmware's behaviour on the wire: a pure, clock-free state machine.

This is what the ESP32 firmware does, written once in Python so the emulator *is* the firmware
(DESIGN.md example 2). It parses the same bytes (`receive`), refuses what the firmware refuses and
counts it by reason, and answers with the frames the firmware would send. Time is passed in as
the device's uptime in microseconds (`now_us`); nothing here reads a clock or touches a socket.
The caller (sim_device/emulator.py, or a unit test) owns time, the link and the hardware.

States (firmware_protocol.messages.DeviceState):

    DISARMED --Arm (live heartbeat)--> ARMED --Release--> RELEASED (flying)
    ARMED/RELEASED --Disarm, or station heartbeat lost for 1 s--> DISARMED
    any state --Abort--> ABORTED (latched) --ResetAbort--> DISARMED

The rules are those of firmware_protocol/FIRMWARE.md ("Timing rules and what the device must
do"), whose C sketch this mirrors; the timing constants come from firmware_protocol.timing.
Every discrete command gets exactly one Ack or Nack (a command asking for the state the device is
already in is acknowledged, so a resent command whose Ack was lost does not turn into a Nack):

    =========== =================================================================================
    Arm         DISARMED -> ARMED if a station Heartbeat arrived within 1 s, else Nack
                NO_HEARTBEAT; ARMED: Ack; RELEASED: Nack BAD_STATE.
    Release     ARMED -> RELEASED (fires the releaser); RELEASED: Ack; DISARMED: Nack NOT_ARMED.
    Disarm      ARMED/RELEASED/DISARMED -> DISARMED.
    Abort       every state -> ABORTED (thrust 0, mass neutral), latched; Ack.
    ResetAbort  ABORTED/DISARMED -> DISARMED; ARMED/RELEASED: Nack BAD_STATE.
    Hello       answered with Identity (echoing the nonce), in every state.
    Setpoint    not acknowledged when accepted (Telemetry.last_setpoint_seq says so); refused
                with Nack NOT_ARMED while DISARMED, Nack OUT_OF_RANGE when valid_for_ms is 0.
    others      a device-to-station message sent to the device: Nack UNKNOWN_COMMAND.
    =========== =================================================================================

While ABORTED every command but Abort, ResetAbort and Hello (and Setpoints) is refused with
Nack ABORTED: only ResetAbort leaves the latch.

Actuators: a setpoint is clamped on receipt to the vehicle's limits (thrust to [min, max] gf
once RELEASED, [0, max] while still in the releaser; δx, δy to ±limit mm) and applied for
`min(valid_for_ms, 250 ms)`; ARMED or RELEASED with an unexpired setpoint drives it, anything
else drives thrust 0 and the moving mass at neutral. The watchdog is evaluated on every received
frame and every `tick` (the caller's control period bounds its resolution):

    LINK_LOST         no station heartbeat for 1 s (or none since boot): thrust 0, ARMED or
                      RELEASED becomes DISARMED (never re-armed by itself)
    SETPOINT_TIMEOUT  ARMED or RELEASED without a valid setpoint: mass neutral, thrust cut
                      (stays armed, resumes with the next valid setpoint)
    OK                otherwise

Periodic output from `tick`: Heartbeat every 100 ms (echoing the station's last heartbeat) and
Telemetry every `telemetry_period_us` (20 ms, 50 Hz, by default), on the device clock. A new
Firmware object is a fresh boot: new boot id, sequence from 0, rejection counts zero, DISARMED;
`boot_frames` is its boot Identity.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from firmware_protocol.codec import DEVICE_MAX_PEERS, Codec, DecodeError, Frame
from firmware_protocol.messages import (
    AGE_UNKNOWN_MS,
    Abort,
    Ack,
    Arm,
    Capability,
    DeviceState,
    Disarm,
    Heartbeat,
    Hello,
    Identity,
    Nack,
    NackReason,
    Reject,
    Release,
    ResetAbort,
    Setpoint,
    Telemetry,
    WatchdogState,
    pack_version,
)
from firmware_protocol.schema import PROTOCOL_VERSION
from firmware_protocol.timing import (
    DEVICE_HEARTBEAT_PERIOD_MS,
    LINK_LOST_MS,
    SETPOINT_TIMEOUT_MS,
    TELEMETRY_PERIOD_MS,
)

FIRMWARE_VERSION = pack_version(0, 4, 0)
SETPOINT_TIMEOUT_US = SETPOINT_TIMEOUT_MS * 1000
LINK_LOST_US = LINK_LOST_MS * 1000
HEARTBEAT_PERIOD_US = DEVICE_HEARTBEAT_PERIOD_MS * 1000
_COUNT_WRAP = 1 << 16


class Hardware(Protocol):
    """What the firmware drives and reads: actuators, releaser, IMU, battery (SI-free units)."""

    def command(self, thrust_gf: float, delta_x_mm: float, delta_y_mm: float) -> None: ...

    def release(self) -> None: ...

    def imu(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """((roll, pitch, yaw) rad, (p, q, r) rad/s)."""
        ...

    def battery_v(self) -> float: ...


@dataclass(frozen=True)
class FirmwareConfig:
    """The limits and identity flashed into one vehicle."""

    device_id: int = 1
    """Identity.device_id, and the frame header's sender id (so 1..255)."""
    thrust_range_gf: tuple[float, float] = (1.0, 15.0)
    delta_limit_mm: float = 45.0
    telemetry_period_us: int = TELEMETRY_PERIOD_MS * 1000
    capabilities: int = int(
        Capability.MOVING_MASS_X
        | Capability.MOVING_MASS_Y
        | Capability.SINGLE_THRUSTER
        | Capability.RELEASER
        | Capability.IMU
        | Capability.BATTERY_MONITOR
        | Capability.EMULATED
    )

    def __post_init__(self) -> None:
        if not 1 <= self.device_id <= 255:
            raise ValueError(f"FirmwareConfig.device_id {self.device_id}: expected 1..255")
        low, high = self.thrust_range_gf
        if not 0 <= low <= high:
            raise ValueError(
                f"FirmwareConfig.thrust_range_gf {self.thrust_range_gf}: 0 ≤ min ≤ max"
            )
        if not self.delta_limit_mm >= 0:
            raise ValueError(f"FirmwareConfig.delta_limit_mm {self.delta_limit_mm}: expected ≥ 0")
        if not 1000 <= self.telemetry_period_us <= 1_000_000:
            raise ValueError(
                f"FirmwareConfig.telemetry_period_us {self.telemetry_period_us}: 1 ms to 1 s"
            )


@dataclass
class _AcceptedSetpoint:
    sequence: int
    message: Setpoint
    received_us: int
    expires_us: int


def _clip(value: float, low: float, high: float) -> float:
    return min(high, max(low, value))


def _age_ms(now_us: int, then_us: int | None) -> int:
    """Milliseconds since `then_us`; AGE_UNKNOWN_MS for never, or 65.535 s and older."""
    if then_us is None:
        return AGE_UNKNOWN_MS
    return min(AGE_UNKNOWN_MS, max(0, now_us - then_us) // 1000)


class Firmware:
    """One boot of the vehicle firmware; see the module docstring for its rules."""

    def __init__(
        self,
        config: FirmwareConfig,
        hardware: Hardware,
        *,
        key: bytes | None,
        boot_id: int,
    ) -> None:
        self.config = config
        self.hardware = hardware
        self.boot_id = boot_id & 0xFFFFFFFF
        # The ESP32's replay table holds DEVICE_MAX_PEERS senders; refuse what it refuses. A
        # boot speaks its own session (firmware_protocol/session.py): frames signed for another
        # boot's session fail their tag, however fresh their sequence looks to an empty table.
        self._codec = Codec(config.device_id, key, max_peers=DEVICE_MAX_PEERS, boot_id=self.boot_id)
        self.capabilities = config.capabilities | (int(Capability.SIGNING) if key else 0)
        self.state = DeviceState.DISARMED
        self.watchdog = WatchdogState.LINK_LOST
        self.rejected = [0] * len(Reject)
        self.setpoints_accepted = 0
        self._setpoint: _AcceptedSetpoint | None = None
        self._heartbeat: tuple[int, int, int] | None = None  # (sequence, timestamp_us, received)
        self._next_heartbeat_us = 0
        self._next_telemetry_us = 0
        self._output = (0.0, 0.0, 0.0)
        self.hardware.command(*self._output)

    # -- input ----------------------------------------------------------------------------------
    def boot_frames(self, now_us: int) -> list[bytes]:
        """The Identity the firmware announces at boot (hello_nonce 0)."""
        return [self._encode(self._identity(0), now_us)]

    def count_rejected(self, reason: Reject, count: int = 1) -> None:
        """Count frames refused before they reached `receive` (e.g. by the link's gate)."""
        index = reason.value - 1
        self.rejected[index] = (self.rejected[index] + count) % _COUNT_WRAP

    def receive(self, data: bytes, now_us: int) -> list[bytes]:
        """Parse one datagram as the firmware does; returns the frames to send in answer."""
        try:
            frame = self._codec.decode(data)
        except DecodeError as exc:
            self.count_rejected(exc.reason)
            return []
        return self._handle(frame, now_us)

    def _handle(self, frame: Frame, now_us: int) -> list[bytes]:
        message = frame.message
        sequence = frame.header.sequence
        if isinstance(message, Heartbeat):
            self._heartbeat = (sequence, frame.header.timestamp_us, now_us)
            self._update(now_us)
            return []
        if isinstance(message, Hello):
            return [self._encode(self._identity(message.nonce), now_us)]
        if isinstance(message, Setpoint):
            reason = self._accept_setpoint(sequence, message, now_us)
            self._update(now_us)
            return [] if reason is None else [self._nack(frame, reason, now_us)]
        handler = self._COMMANDS.get(type(message))
        if handler is None:
            return [self._nack(frame, NackReason.UNKNOWN_COMMAND, now_us)]
        reason = handler(self, now_us)
        self._update(now_us)
        if reason is None:
            ack = Ack(command_msg_id=frame.header.msg_id, command_seq=sequence)
            return [self._encode(ack, now_us)]
        return [self._nack(frame, reason, now_us)]

    # -- commands (each returns None to acknowledge, or the reason to refuse) -----------------
    def _arm(self, now_us: int) -> NackReason | None:
        if self.state is DeviceState.ABORTED:
            return NackReason.ABORTED
        if self.state is DeviceState.RELEASED:
            return NackReason.BAD_STATE
        if self.state is DeviceState.DISARMED:
            if not self._heartbeat_within(now_us, LINK_LOST_US):
                return NackReason.NO_HEARTBEAT
            self.state = DeviceState.ARMED
        return None

    def _release(self, now_us: int) -> NackReason | None:
        if self.state is DeviceState.ABORTED:
            return NackReason.ABORTED
        if self.state is DeviceState.DISARMED:
            return NackReason.NOT_ARMED
        if self.state is DeviceState.ARMED:
            self.state = DeviceState.RELEASED
            self.hardware.release()
        return None

    def _disarm(self, now_us: int) -> NackReason | None:
        if self.state is DeviceState.ABORTED:
            return NackReason.ABORTED
        self.state = DeviceState.DISARMED
        return None

    def _abort(self, now_us: int) -> NackReason | None:
        self.state = DeviceState.ABORTED
        return None

    def _reset_abort(self, now_us: int) -> NackReason | None:
        if self.state in (DeviceState.ARMED, DeviceState.RELEASED):
            return NackReason.BAD_STATE
        self.state = DeviceState.DISARMED
        return None

    _COMMANDS = {
        Arm: _arm,
        Release: _release,
        Disarm: _disarm,
        Abort: _abort,
        ResetAbort: _reset_abort,
    }

    def _accept_setpoint(self, sequence: int, sp: Setpoint, now_us: int) -> NackReason | None:
        if self.state is DeviceState.ABORTED:
            return NackReason.ABORTED
        if self.state is DeviceState.DISARMED:
            return NackReason.NOT_ARMED
        if sp.valid_for_ms == 0:
            return NackReason.OUT_OF_RANGE
        low, high = self.config.thrust_range_gf
        if self.state is DeviceState.ARMED:
            low = 0.0  # still in the releaser: the propeller may stand still
        limit = self.config.delta_limit_mm
        clamped = Setpoint(
            thrust_gf=_clip(sp.thrust_gf, low, high),
            delta_x_mm=_clip(sp.delta_x_mm, -limit, limit),
            delta_y_mm=_clip(sp.delta_y_mm, -limit, limit),
            valid_for_ms=sp.valid_for_ms,
        )
        valid_us = min(sp.valid_for_ms * 1000, SETPOINT_TIMEOUT_US)
        self._setpoint = _AcceptedSetpoint(sequence, clamped, now_us, now_us + valid_us)
        self.setpoints_accepted += 1
        return None

    # -- time ----------------------------------------------------------------------------------
    def tick(self, now_us: int) -> list[bytes]:
        """The control tick: watchdog and actuators, then any Heartbeat/Telemetry now due."""
        self._update(now_us)
        out = []
        if now_us >= self._next_heartbeat_us:
            out.append(self._encode(self._device_heartbeat(now_us), now_us))
            self._next_heartbeat_us = _next_due(
                self._next_heartbeat_us, HEARTBEAT_PERIOD_US, now_us
            )
        if now_us >= self._next_telemetry_us:
            out.append(self._encode(self.telemetry(now_us), now_us))
            self._next_telemetry_us = _next_due(
                self._next_telemetry_us, self.config.telemetry_period_us, now_us
            )
        return out

    def _heartbeat_within(self, now_us: int, window_us: int) -> bool:
        return self._heartbeat is not None and now_us - self._heartbeat[2] <= window_us

    def _update(self, now_us: int) -> None:
        """Apply the watchdog and drive the actuators for the current state."""
        if not self._heartbeat_within(now_us, LINK_LOST_US):
            self.watchdog = WatchdogState.LINK_LOST
            if self.state in (DeviceState.ARMED, DeviceState.RELEASED):
                self.state = DeviceState.DISARMED
        elif self.state in (DeviceState.ARMED, DeviceState.RELEASED) and (
            self._setpoint is None or now_us >= self._setpoint.expires_us
        ):
            self.watchdog = WatchdogState.SETPOINT_TIMEOUT
        else:
            self.watchdog = WatchdogState.OK
        output = (0.0, 0.0, 0.0)
        driving = self.state in (DeviceState.ARMED, DeviceState.RELEASED)
        if driving and self.watchdog is WatchdogState.OK and self._setpoint is not None:
            sp = self._setpoint.message
            output = (sp.thrust_gf, sp.delta_x_mm, sp.delta_y_mm)
        if output != self._output:
            self._output = output
            self.hardware.command(*output)

    # -- output --------------------------------------------------------------------------------
    @property
    def applied(self) -> tuple[float, float, float]:
        """(thrust_gf, delta_x_mm, delta_y_mm) the firmware drives now."""
        return self._output

    @property
    def setpoint_rx_us(self) -> int | None:
        """Uptime when the setpoint in force (the last accepted) arrived; None if none yet."""
        return None if self._setpoint is None else self._setpoint.received_us

    @property
    def heartbeat_rx_us(self) -> int | None:
        """Uptime when the last station Heartbeat arrived; None if none this boot."""
        return None if self._heartbeat is None else self._heartbeat[2]

    def telemetry(self, now_us: int) -> Telemetry:
        (roll, pitch, yaw), (p, q, r) = self.hardware.imu()
        sp = self._setpoint
        return Telemetry(
            state=self.state,
            watchdog=self.watchdog,
            thrust_gf=self._output[0],
            delta_x_mm=self._output[1],
            delta_y_mm=self._output[2],
            battery_v=self.hardware.battery_v(),
            roll_rad=roll,
            pitch_rad=pitch,
            yaw_rad=yaw,
            p_radps=p,
            q_radps=q,
            r_radps=r,
            last_setpoint_seq=0 if sp is None else sp.sequence,
            setpoint_age_ms=_age_ms(now_us, None if sp is None else sp.received_us),
            heartbeat_age_ms=_age_ms(
                now_us, None if self._heartbeat is None else self._heartbeat[2]
            ),
            rejected_counts=tuple(self.rejected),
        )

    def _device_heartbeat(self, now_us: int) -> Heartbeat:
        if self._heartbeat is None:
            return Heartbeat()
        sequence, timestamp_us, received_us = self._heartbeat
        return Heartbeat(
            echo_sequence=sequence,
            echo_timestamp_us=timestamp_us,
            echo_delay_us=min(now_us - received_us, 0xFFFFFFFF),
        )

    def _identity(self, nonce: int) -> Identity:
        return Identity(
            device_id=self.config.device_id,
            firmware_version=FIRMWARE_VERSION,
            protocol_version=PROTOCOL_VERSION,
            capabilities=self.capabilities,
            boot_id=self.boot_id,
            hello_nonce=nonce,
        )

    def _nack(self, frame: Frame, reason: NackReason, now_us: int) -> bytes:
        nack = Nack(command_msg_id=frame.header.msg_id, command_seq=frame.header.sequence,
                    reason=reason)  # fmt: skip
        return self._encode(nack, now_us)

    def _encode(self, message: object, now_us: int) -> bytes:
        return self._codec.encode(message, timestamp_us=now_us)


def _next_due(previous_us: int, period_us: int, now_us: int) -> int:
    """The next deadline on the period grid; after a stall, skip missed slots (no burst)."""
    due = previous_us + period_us
    return due if due > now_us else now_us + period_us - (now_us - previous_us) % period_us
