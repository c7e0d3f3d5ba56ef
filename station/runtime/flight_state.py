"""The station's flight state machine: pure and clock-free (times are passed in, in seconds).

    DISCONNECTED --Identity--> CONNECTED --rates in band--> READY --arm (device ARMED)--> ARMED
    ARMED --release (device RELEASED)--> FLYING --flight over--> ENDED
    (the arm and the release this station's own: a vehicle armed under another session is not
    flown, see below)
    every state --abort (operator, safety, device)--> ABORTED, latched until the reset-abort intent
    while the device is disarmed (DISARMED or ABORTED); the same intent readies an ENDED station
    for another flight

CONNECTED is "connected but not ready": `readiness_reasons` says in words why (heartbeat,
telemetry or mocap rate outside its band, link silent; and, given a `VehicleCheck`, the vehicle
itself: no fresh pose, off the releaser, an implausible altitude, a low battery:
station/runtime/readiness.py). Arming is refused unless READY, with the reason. `refusal(kind)`
says what `apply_intent` would answer, without applying anything, so a dashboard can disable
what would be refused and say why. The device's own state (from Telemetry) confirms ARMED and
FLYING, and a device that reports ABORTED, disarms itself in flight or reboots in flight
latches ABORTED here too.

A station flies only the vehicle it armed and released itself. The device's ARMED confirms ARMED
here only after this station's own Arm was accepted (and not refused or left unanswered since:
`arm_failed`), and its RELEASED confirms FLYING only after this station's own Release. A device
that reports ARMED or RELEASED otherwise is armed under another session (a station killed
mid-flight, within its 1 s failsafe; another station flying it): `foreign` is set, the station
stays CONNECTED with that reason first, never goes ARMED or FLYING, and `vouches` is False so
the runtime withholds its Heartbeat too: a heartbeat tells the device a station in charge of it
is alive, and would keep the dead station's vehicle armed (thrust cut by the setpoint watchdog,
yet ready to obey the next setpoint from anyone) instead of letting its link-loss watchdog
disarm it within 1 s. Abort still works. Once the device reports DISARMED (or ABORTED) the flag
clears and readiness takes its course (docs/experiments.md, Station restarts and orphans).
Taking over such a vehicle is not offered: abort it, or let it disarm, and arm it from here.

An Arm or a Release that goes unanswered (every retry lost, station/runtime/device_session.py)
may still have reached the device. `command_unanswered` then returns True: the runtime sends
Disarm, the station leaves ARMED for CONNECTED (the vehicle never released, so nothing flies),
`vouches` is False until the device reports DISARMED (its link-loss watchdog disarms it even if
the Disarm is lost too), and an ARMED meanwhile is this station's own doing, not another
session's. A RELEASED meanwhile (the Release arrived, every answer to it lost) aborts: the
vehicle left the releaser with nobody flying it.

Operator intents (`Intent`) are plain values the dashboard or a script enqueues; the runtime
applies them on its loop thread with `apply_intent`, which returns a `Decision` (accepted, and the
reason when refused) and never touches a socket: the runtime sends what the decision asks for.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

from firmware_protocol.messages import DeviceState
from firmware_protocol.timing import (
    DEVICE_HEARTBEAT_PERIOD_MS,
    LINK_LOST_MS,
    TELEMETRY_PERIOD_MS,
)
from station.mocap.datagram import RATE_HZ as DATAGRAM_RATE_HZ
from station.runtime.readiness import ReadinessRules, VehicleCheck, vehicle_reasons


class FlightState(enum.Enum):
    DISCONNECTED = "DISCONNECTED"
    CONNECTED = "CONNECTED"
    READY = "READY"
    ARMED = "ARMED"
    FLYING = "FLYING"
    ENDED = "ENDED"
    ABORTED = "ABORTED"


class IntentKind(enum.Enum):
    ARM = "arm"
    RELEASE = "release"
    ABORT = "abort"
    RESET_ABORT = "reset-abort"
    MODE = "mode"


@dataclass(frozen=True)
class Intent:
    """An operator's request; `value` is the controller name for MODE, the reason for ABORT."""

    kind: IntentKind
    value: str = ""


@dataclass(frozen=True)
class Decision:
    accepted: bool
    reason: str = ""


@dataclass(frozen=True)
class RateBand:
    """Acceptable received rate of one stream, Hz (half to twice the nominal by default)."""

    name: str
    low_hz: float
    high_hz: float

    @classmethod
    def around(cls, name: str, nominal_hz: float) -> RateBand:
        return cls(name, 0.5 * nominal_hz, 2.0 * nominal_hz)


DEFAULT_BANDS = (
    RateBand.around("device heartbeat", 1000 / DEVICE_HEARTBEAT_PERIOD_MS),
    RateBand.around("telemetry", 1000 / TELEMETRY_PERIOD_MS),
    RateBand.around("mocap", DATAGRAM_RATE_HZ),
)


class RateWindow:
    """Arrivals in the last `window_s` seconds, as a rate (Hz); times are the caller's."""

    def __init__(self, window_s: float = 1.0) -> None:
        self.window_s = window_s
        self._times: deque[float] = deque()
        self.started_s: float | None = None

    def add(self, t_s: float) -> None:
        if self.started_s is None:
            self.started_s = t_s
        self._times.append(t_s)

    def rate_hz(self, t_s: float) -> float:
        times = self._times
        while times and times[0] <= t_s - self.window_s:
            times.popleft()
        return len(times) / self.window_s


def readiness_reasons(rates_hz: dict[str, float], bands: tuple[RateBand, ...]) -> list[str]:
    """Why the vehicle is not ready, in words; empty when every rate is inside its band."""
    reasons = []
    for band in bands:
        rate = rates_hz.get(band.name, 0.0)
        if rate <= 0.0:
            reasons.append(f"no {band.name} received in the last second")
        elif not band.low_hz <= rate <= band.high_hz:
            reasons.append(
                f"{band.name} at {rate:.0f} Hz, outside {band.low_hz:.0f}-{band.high_hz:.0f} Hz"
            )
    return reasons


_DISARMED_ON_DEVICE = (DeviceState.DISARMED, DeviceState.ABORTED)
_ARMED_ON_DEVICE = (DeviceState.ARMED, DeviceState.RELEASED)
_BEFORE_FLIGHT = (FlightState.DISCONNECTED, FlightState.CONNECTED, FlightState.READY)
"""The states in which the station has not armed the vehicle (ENDED and ABORTED follow a flight
of its own, or an abort the station keeps sending: a device still armed then is winding down)."""


def foreign_reason(device_state: DeviceState) -> str:
    """Why a vehicle armed under another session is not flown from here, in words."""
    what = "RELEASED (flying)" if device_state is DeviceState.RELEASED else "ARMED"
    return (
        f"the vehicle is {what} under another session, not armed by this station: nothing"
        " commands it from here until the device reports DISARMED (its watchdog disarms it 1 s"
        " after that station's last heartbeat); Abort stops it now"
    )


class FlightStateMachine:
    """See the module docstring. Call the `on_*` inputs and `apply_intent` from one thread."""

    def __init__(
        self, bands: tuple[RateBand, ...] = DEFAULT_BANDS, rules: ReadinessRules | None = None
    ) -> None:
        self.bands = bands
        self.rules = rules or ReadinessRules()
        self.state = FlightState.DISCONNECTED
        self.reasons: list[str] = ["no Identity from the device yet"]
        self.abort_reason = ""
        self.end_reason = ""
        self.boot_id: int | None = None
        self.device_state: DeviceState | None = None
        self.mode = ""
        self.reset_pending = False
        """A reset was accepted; the latch clears once the device reports DISARMED."""
        self.foreign = False
        """The device reports ARMED or RELEASED, and not by this station's arming (module
        docstring)."""
        self._arm_pending = False
        self._release_pending = False
        self._disarming = False
        """An unanswered Arm or Release was given up and Disarm sent (module docstring)."""
        self.events: list[tuple[float, str]] = []
        """(t_s, what happened) in order; the runtime logs and shows them."""

    # -- inputs ----------------------------------------------------------------------------------
    def on_identity(self, boot_id: int, t_s: float) -> None:
        if self.boot_id is not None and boot_id != self.boot_id:
            self._event(t_s, f"device rebooted (boot id {self.boot_id} -> {boot_id})")
            self._arm_pending = self._release_pending = self._disarming = False  # DISARMED
            if self.state in (FlightState.ARMED, FlightState.FLYING):
                self._abort(t_s, "the device rebooted during the flight")
            elif self.state is not FlightState.ABORTED:
                self._go(t_s, FlightState.CONNECTED)
        elif self.state is FlightState.DISCONNECTED:
            self._go(t_s, FlightState.CONNECTED)
        self.boot_id = boot_id

    def on_device_state(self, device_state: DeviceState, t_s: float) -> None:
        """The state a Telemetry frame reports."""
        self.device_state = device_state
        if self._disarming:
            self._note_disarming(device_state, t_s)
        self._note_foreign(device_state, t_s)
        s = self.state
        if s is FlightState.ABORTED and self.reset_pending:
            if device_state is DeviceState.DISARMED:
                self._clear(t_s)
        elif device_state is DeviceState.ABORTED and s is not FlightState.ABORTED:
            self._abort(t_s, "the device reports ABORTED")
        elif s is FlightState.READY and device_state is DeviceState.ARMED and self._arm_pending:
            self._arm_pending = False
            self._go(t_s, FlightState.ARMED)
        elif s is FlightState.ARMED and device_state is DeviceState.RELEASED:
            if self._release_pending:
                self._release_pending = False
                self._go(t_s, FlightState.FLYING)
            else:
                self._abort(t_s, "the device reports RELEASED, but this station did not release it")
        elif s in (FlightState.ARMED, FlightState.FLYING) and device_state in _DISARMED_ON_DEVICE:
            self._abort(t_s, "the device disarmed itself (watchdog: link or heartbeat lost)")

    def arm_failed(self, t_s: float) -> None:
        """This station's Arm was refused by the device or went unanswered: a later ARMED is
        not its doing."""
        if self._arm_pending:
            self._arm_pending = False
            self._event(t_s, "arm not confirmed by the device: arm again to fly")

    def command_unanswered(self, name: str, t_s: float) -> bool:
        """This station's `name` ("Arm", "Release", ...) went unanswered after every retry.
        True when the runtime must send Disarm: an Arm or a Release that may have reached the
        device (module docstring)."""
        if name == "Arm" and self._arm_pending:
            self._arm_pending = False
            self._disarming = True
            self._event(t_s, "arm unanswered by the device: Disarm sent; arm again to fly")
            if self.state is FlightState.READY:
                self._go(t_s, FlightState.CONNECTED, "waiting for the device to disarm")
            return True
        if name == "Release" and self.state is FlightState.ARMED and self._release_pending:
            self._release_pending = False
            self._disarming = True
            self._go(
                t_s,
                FlightState.CONNECTED,
                "release unanswered by the device: Disarm sent, the vehicle stays in the"
                " releaser; arm and release again to fly",
            )
            return True
        return False

    @property
    def vouches(self) -> bool:
        """Whether the station's Heartbeat may tell the device that a station in charge of it
        is alive: once the device's state is known, and not while it is armed under another
        session or being disarmed after an unanswered command (module docstring)."""
        return self.device_state is not None and not self.foreign and not self._disarming

    def on_rates(
        self,
        rates_hz: dict[str, float],
        link_age_s: float,
        t_s: float,
        holds: Sequence[str] = (),
        vehicle: VehicleCheck | None = None,
    ) -> None:
        """Stream rates over the last second and the age of the newest device frame; `holds`
        are the shell's own reasons not to be READY (e.g. a flight log that cannot be written);
        `vehicle`, the pose and battery to judge by `rules` (not while FLYING: a vehicle in
        flight is off the releaser by design)."""
        reasons = [*holds, *readiness_reasons(rates_hz, self.bands)]
        if vehicle is not None and self.state is not FlightState.FLYING:
            reasons += vehicle_reasons(vehicle, self.rules)
        if self.foreign and self.device_state is not None:
            reasons.insert(0, foreign_reason(self.device_state))
        if self._disarming:
            reasons.insert(0, "waiting for the device to report DISARMED (Disarm sent)")
        if link_age_s * 1000 >= LINK_LOST_MS:
            if math.isfinite(link_age_s):
                reasons.insert(0, f"device link lost: nothing received for {link_age_s:.1f} s")
            else:
                reasons.insert(0, "nothing received from the device yet")
            if self.state is FlightState.CONNECTED or self.state is FlightState.READY:
                self._go(t_s, FlightState.DISCONNECTED)
            elif self.state in (FlightState.ARMED, FlightState.FLYING):
                self._abort(t_s, reasons[0])
        elif self.state is FlightState.DISCONNECTED and self.boot_id is not None:
            # The same device is heard again (a reboot would have sent a new Identity).
            self._go(t_s, FlightState.CONNECTED, "device link back")
        self.reasons = reasons
        if self.state is FlightState.CONNECTED and not reasons:
            self._go(t_s, FlightState.READY)
        elif self.state is FlightState.READY and reasons:
            self._go(t_s, FlightState.CONNECTED)

    def end_flight(self, reason: str, t_s: float) -> None:
        if self.state is FlightState.FLYING:
            self.end_reason = reason
            self._go(t_s, FlightState.ENDED, reason)

    def abort(self, reason: str, t_s: float) -> None:
        """A safety abort (or any caller's): works from every state, latches."""
        if self.state is not FlightState.ABORTED:
            self._abort(t_s, reason)

    # -- operator intents ------------------------------------------------------------------------
    def refusal(self, kind: IntentKind) -> str:
        """Why `apply_intent` would refuse an intent of this kind now, in words; "" when it
        would accept it (ABORT always). Applies nothing."""
        s = self.state
        if kind is IntentKind.ARM and s is not FlightState.READY:
            if s is FlightState.ABORTED:
                why = f"abort latched ({self.abort_reason}); reset it first"
            else:
                why = "; ".join(self.reasons) or f"state is {s.value}"
            return f"arm refused: not READY ({why})"
        if kind is IntentKind.RELEASE and s is not FlightState.ARMED:
            return f"release refused: state is {s.value}, not ARMED"
        if kind is IntentKind.RESET_ABORT:
            if s not in (FlightState.ABORTED, FlightState.ENDED):
                return f"reset refused: nothing to reset (state {s.value})"
            if self.device_state not in (None, *_DISARMED_ON_DEVICE):
                return "reset refused: the device is not disarmed"
        if kind is IntentKind.MODE and s in (FlightState.ARMED, FlightState.FLYING):
            return f"mode change refused while {s.value}"
        return ""

    def apply_intent(self, intent: Intent, t_s: float) -> Decision:
        kind, s = intent.kind, self.state
        if kind is IntentKind.ABORT:
            self.abort(intent.value or "operator abort", t_s)
            return Decision(True)
        refused = self.refusal(kind)
        if refused:
            return self._refuse(t_s, refused)
        if kind is IntentKind.ARM:
            self._arm_pending = True
            return Decision(True)
        if kind is IntentKind.RELEASE:
            self._release_pending = True
            return Decision(True)
        if kind is IntentKind.RESET_ABORT:
            if s is FlightState.ABORTED and self.device_state is DeviceState.ABORTED:
                # The latch clears when the device reports it has left ABORTED: telemetry sent
                # before it handled ResetAbort must not re-latch a cleared station.
                self.reset_pending = True
                self._event(t_s, "reset requested: waiting for the device to leave ABORTED")
            else:
                self._clear(t_s)
            return Decision(True)
        if kind is IntentKind.MODE:
            self.mode = intent.value
            self._event(t_s, f"controller mode {intent.value}")
            return Decision(True)
        return self._refuse(t_s, f"unknown intent {intent}")

    # -- internals -------------------------------------------------------------------------------
    def _note_disarming(self, device_state: DeviceState, t_s: float) -> None:
        """While disarming after an unanswered command: done once the device is disarmed; a
        RELEASED means the Release arrived with nobody flying the vehicle (module docstring)."""
        if device_state in _DISARMED_ON_DEVICE:
            self._disarming = False
            self._event(t_s, f"the device reports {device_state.name}")
        elif device_state is DeviceState.RELEASED and self.state is not FlightState.ABORTED:
            self._disarming = False
            self._abort(t_s, "the device reports RELEASED after this station gave the release up")

    def _note_foreign(self, device_state: DeviceState, t_s: float) -> None:
        """Set `foreign` when the device reports ARMED or RELEASED before this station armed it;
        clear it when the device reports a disarmed state (module docstring)."""
        if device_state not in _ARMED_ON_DEVICE:
            if self.foreign:
                self.foreign = False
                self._event(t_s, f"the vehicle armed under another session is {device_state.name}")
            return
        ours = device_state is DeviceState.ARMED and (self._arm_pending or self._disarming)
        if self.foreign or ours or self.state not in _BEFORE_FLIGHT:
            return
        self.foreign = True
        reason = foreign_reason(device_state)
        self._event(t_s, f"{reason}; this station sends it no heartbeat and no setpoint")
        self.reasons = [reason, *self.reasons]
        if self.state is FlightState.READY:
            self._go(t_s, FlightState.CONNECTED, "the vehicle is armed under another session")

    def _abort(self, t_s: float, reason: str) -> None:
        self.abort_reason = reason
        self.reset_pending = False
        self._go(t_s, FlightState.ABORTED, reason)

    def _clear(self, t_s: float) -> None:
        self.abort_reason = self.end_reason = ""
        self.reset_pending = self._arm_pending = self._release_pending = False
        self._disarming = False
        connected = self.boot_id is not None
        self._go(t_s, FlightState.CONNECTED if connected else FlightState.DISCONNECTED, "reset")

    def _go(self, t_s: float, state: FlightState, why: str = "") -> None:
        if state is not self.state:
            self._event(t_s, f"{self.state.value} -> {state.value}" + (f": {why}" if why else ""))
            self.state = state

    def _refuse(self, t_s: float, reason: str) -> Decision:
        self._event(t_s, reason)
        return Decision(False, reason)

    def _event(self, t_s: float, text: str) -> None:
        self.events.append((t_s, text))
