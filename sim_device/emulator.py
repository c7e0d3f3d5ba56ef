"""The device emulator's core: firmware + world + faulty links on one event-driven clock.

`Emulator` is clock-free like its parts: the caller says what time it is (`advance_to(t_us)`,
`receive(data, t_us)`, integer microseconds of emulator time) and the emulator runs every event
due by then, in time order:

* control ticks every `control_period_us` (5 ms): world integrated to the tick, firmware tick
  (watchdog, actuators, heartbeat 10 Hz, telemetry 50 Hz); a ground-truth record every 10 ms;
* mocap exposures (60 Hz: the world integrates to the exact capture time) and their deliveries
  (after latency and jitter) as mocap datagrams;
* uplink frames leaving the fault channel (the world is integrated to their arrival before the
  firmware acts on them), downlink frames leaving theirs;
* device reboots from the fault configuration (or `reboot()`).

The two shells in `sim_device/runner.py` drive it: on the wall clock (hardware-in-the-loop) or in
lockstep on a simulated clock under a test's control. The device link is opened with `LinkGate`
as its codec, so only authentic datagrams set a UDP reply address (the firmware answers the last
station that sent an authentic frame, not whoever sent a datagram), while the gate's refusals are
counted in the firmware's telemetry like every other refusal.
"""

from __future__ import annotations

import math
import random
import secrets
import threading
from collections import deque
from dataclasses import dataclass
from typing import Any

from comms import Link, LinkError
from firmware_protocol import mocap_wire, truth_wire
from firmware_protocol.codec import DEVICE_MAX_PEERS, Codec, DecodeError, Header
from firmware_protocol.messages import Reject
from sim_device.faults import FaultConfig, FaultyChannel
from sim_device.firmware import Firmware, FirmwareConfig
from sim_device.world import World

CONTROL_PERIOD_US = 5_000
"""The firmware's control loop (200 Hz); divides the telemetry (25, 20 ms) and heartbeat periods."""
TRUTH_PERIOD_US = 10_000


@dataclass(frozen=True)
class Datagram:
    """What the device link hands over: the checked header and the raw bytes for the firmware."""

    header: Header
    data: bytes


class LinkGate:
    """A codec-shaped authenticity check for the device link (runs on its receive thread).

    `decode` checks a datagram in full (framing, CRC, tag with the device key, and a replay
    window of its own, as the firmware keeps one): an authentic, fresh one comes through as a
    `Datagram` for the firmware to decode again; a refused one raises, so the link drops it and
    keeps its reply address, and its reason waits in `drain_refused()` for the firmware's
    counters. The replay check belongs here too: an authentic frame captured and re-sent from
    another address must not redirect the telemetry to it. Like the firmware's, its codec speaks
    the current boot's session and forgets every sender at a reboot (`new_boot`), exactly as the
    ESP32's memory does. Thread-safe.
    """

    def __init__(self, key: bytes | None, device_id: int) -> None:
        self._key, self._device_id = key, device_id
        self._codec = Codec(device_id, key, max_peers=DEVICE_MAX_PEERS)
        self._refused: deque[Reject] = deque()
        self._lock = threading.Lock()
        self.refused_total = 0

    def new_boot(self, boot_id: int) -> None:
        """The device booted as `boot_id`: an empty replay table, that boot's session."""
        self._codec = Codec(self._device_id, self._key, max_peers=DEVICE_MAX_PEERS, boot_id=boot_id)

    def decode(self, data: bytes) -> Datagram:
        try:
            frame = self._codec.decode(data)
        except DecodeError as exc:
            with self._lock:
                self._refused.append(exc.reason)
                self.refused_total += 1
            raise
        return Datagram(frame.header, bytes(data))

    def drain_refused(self) -> list[Reject]:
        with self._lock:
            reasons = list(self._refused)
            self._refused.clear()
        return reasons


def _send(link: Link | None, data: bytes) -> bool:
    if link is None:
        return False
    try:
        link.send(data)
    except LinkError:
        # No peer yet (UDP before the first authentic frame), or closing: the frame is lost,
        # as a radio's would be.
        return False
    return True


class Emulator:
    """The emulated vehicle on the network; see the module docstring."""

    def __init__(
        self,
        *,
        world: World,
        firmware_config: FirmwareConfig,
        key: bytes | None,
        faults: FaultConfig,
        seed: int,
        device_link: Link | None = None,
        gate: LinkGate | None = None,
        mocap_link: Link | None = None,
        truth_link: Link | None = None,
        body_id: int = 1,
        control_period_us: int = CONTROL_PERIOD_US,
        seeded_boot_ids: bool = False,
    ) -> None:
        self.world = world
        self.firmware_config = firmware_config
        self.key = key
        self.device_link = device_link
        self.gate = gate
        self.mocap_link = mocap_link
        self.truth_link = truth_link
        self.body_id = body_id
        self.control_period_us = control_period_us
        self._seeded_boot_ids = seeded_boot_ids
        self._rng = random.Random(seed)
        self.uplink = FaultyChannel(faults.uplink, random.Random(self._rng.getrandbits(64)))
        self.downlink = FaultyChannel(faults.downlink, random.Random(self._rng.getrandbits(64)))
        self._reboots_us = sorted(round(t * 1e6) for t in faults.reboot_at_s)
        self._faults = faults
        self.mocap_gapped = 0
        self.t_us = 0
        self._next_tick_us = 0
        self._next_truth_us = 0
        self.boots = 0
        self.sent = 0
        self.unsent = 0
        self.mocap_sent = 0
        self._boot()

    # -- the device ----------------------------------------------------------------------------
    @property
    def uptime_us(self) -> int:
        return self.t_us - self.boot_us

    def _boot(self) -> None:
        self.boot_us = self.t_us
        self.boots += 1
        # Random at every boot, as the ESP32's hardware RNG gives it: a boot id anyone could
        # predict would let frames be signed for a session in advance. Seeded only on request.
        boot_id = self._rng.getrandbits(32) if self._seeded_boot_ids else secrets.randbits(32)
        self.firmware = Firmware(
            self.firmware_config, self.world.hardware, key=self.key, boot_id=boot_id or 1
        )
        if self.gate is not None:
            self.gate.new_boot(self.firmware.boot_id)
        if self.device_link is not None:  # the ESP32 forgets where it was answering
            self.device_link.forget_peer()
        self._transmit(self.firmware.boot_frames(0))

    def reboot(self) -> None:
        """Power-cycle the firmware now: DISARMED, sequence from 0, new boot id, uptime 0."""
        self.world.advance_to(self.t_us / 1e6)
        self._boot()

    # -- time ----------------------------------------------------------------------------------
    def next_event_us(self) -> int:
        candidates = [
            self._next_tick_us,
            math.ceil(self.world.next_capture_s() * 1e6),
            self._delivery_us(),
        ]
        for channel in (self.uplink, self.downlink):
            due = channel.next_due_us()
            if due is not None:
                candidates.append(due)
        if self._reboots_us:
            candidates.append(self._reboots_us[0])
        return max(self.t_us, min(candidates))

    def _delivery_us(self) -> int:
        due = self.world.next_delivery_s()
        return math.ceil(due * 1e6) if math.isfinite(due) else 1 << 62

    def advance_to(self, t_us: int) -> None:
        """Run every event due by `t_us` (emulator time, µs), in time order."""
        self._count_gate_refusals()
        while (t := self.next_event_us()) <= t_us:
            self._run_events(t)
        self.t_us = max(self.t_us, t_us)

    def receive(self, data: bytes, t_us: int) -> None:
        """A datagram reached the device's radio at `t_us`; it goes through the uplink faults."""
        self.advance_to(t_us)
        self.uplink.push(data, self.t_us)
        self.advance_to(t_us)

    def _run_events(self, t_us: int) -> None:
        self.t_us = t_us
        t_s = t_us / 1e6
        if self._reboots_us and self._reboots_us[0] <= t_us:
            self._reboots_us.pop(0)
            self.reboot()
        if self.world.next_capture_s() <= t_s + 1e-6:
            self.world.advance_to(max(t_s, self.world.next_capture_s()))
        arrived = self.uplink.pop_due(t_us)
        if arrived:
            self.world.advance_to(t_s)
            for data in arrived:
                self._transmit(self.firmware.receive(data, self.uptime_us))
        if t_us >= self._next_tick_us:
            self.world.advance_to(t_s)
            self._transmit(self.firmware.tick(self.uptime_us))
            self._next_tick_us += self.control_period_us
            if t_us >= self._next_truth_us:
                self._publish_truth()
                self._next_truth_us += TRUTH_PERIOD_US
        # Event times are whole microseconds, rounded up from float seconds: the slack makes sure
        # the frame that set this event is delivered by it (else the loop would not advance).
        for frame in self.world.delivered(t_s + 1e-7):
            self._publish_mocap(frame)
        for data in self.downlink.pop_due(t_us):
            if _send(self.device_link, data):
                self.sent += 1
            else:
                self.unsent += 1

    def _count_gate_refusals(self) -> None:
        if self.gate is not None:
            for reason in self.gate.drain_refused():
                self.firmware.count_rejected(reason)

    # -- output --------------------------------------------------------------------------------
    def _transmit(self, frames: list[bytes]) -> None:
        for data in frames:
            self.downlink.push(data, self.t_us)

    def _publish_truth(self) -> None:
        if self.truth_link is None:
            return
        record: dict[str, Any] = self.world.truth()
        record.update(
            uptime_us=self.uptime_us,
            boot_id=self.firmware.boot_id,
            state=self.firmware.state.name,
            watchdog=self.firmware.watchdog.name,
            output=list(self.firmware.applied),
            setpoint_rx_us=self.firmware.setpoint_rx_us,
            heartbeat_rx_us=self.firmware.heartbeat_rx_us,
        )
        _send(self.truth_link, truth_wire.encode(record))

    def _publish_mocap(self, frame: Any) -> None:
        if self.mocap_link is None:
            return
        released_at = self.world.hardware.released_at_s
        if released_at is not None and self._faults.in_mocap_gap(
            frame.capture_time_s - released_at
        ):
            self.mocap_gapped += 1
            return
        datagram = mocap_wire.MocapDatagram(
            body_id=self.body_id,
            frame_number=frame.frame_number,
            capture_time_us=round(frame.capture_time_s * 1e6),
            position_zup_m=frame.position_zup_m,
            quaternion_xyzw=frame.quaternion_xyzw,
        )
        if _send(self.mocap_link, mocap_wire.encode(datagram)):
            self.mocap_sent += 1

    def summary(self) -> dict[str, Any]:
        """Counters for the exit report (plain JSON)."""
        return {
            "t_s": self.t_us / 1e6,
            "boots": self.boots,
            "boot_id": self.firmware.boot_id,
            "state": self.firmware.state.name,
            "frames_sent": self.sent,
            "frames_unsent": self.unsent,
            "mocap_sent": self.mocap_sent,
            "mocap_gapped": self.mocap_gapped,
            "setpoints_accepted": self.firmware.setpoints_accepted,
            "uplink_lost": self.uplink.lost,
            "downlink_lost": self.downlink.lost,
            "rejected": {
                r.name: n for r, n in zip(Reject, self.firmware.rejected, strict=True) if n
            },
        }
