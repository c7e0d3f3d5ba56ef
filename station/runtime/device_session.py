"""The station's end of the device link: handshake, reboots, heartbeats, commands with retries.

The link is opened raw (no codec on the receive thread, which then only enqueues bytes) and
frames are decoded here, on the control loop's thread.

The session (firmware_protocol/session.py): on a signed link the station sends nothing but
`Hello(nonce)` until an Identity answering that nonce arrives; it then binds its codec to the
device's `boot_id`, and every other frame both ways is signed with that boot's session key. An
Identity that does not answer the latest nonce (the device's announcement at boot, or a
recording) binds nothing: it only prompts a Hello. A rebooted device's frames then stop
verifying (another session: BAD_TAG) or look replayed (its sequence restarted), and it answers
nothing we send (our frames are the old session's); either way, and whenever the device falls
silent, the session sends Hello again and accepts the Identity answering it
(`Codec.accept_reboot` when its sequence looks old), binding to the new boot.

Discrete commands (Arm, Release, Abort, ResetAbort, Disarm) are resent every COMMAND_RETRY_MS
until an Ack or Nack for one of their frames arrives, up to COMMAND_ATTEMPTS times (2 s); the
outcome (acknowledged, refused and why, or unanswered) is returned for the operator. The device
acknowledges a repeated command for the state it is already in. Nothing but Hello is sent
before the session exists: commands wait for it, their attempts unspent. Clock: `now_s` is the
caller's monotonic clock, passed in; timestamps on the wire are station wall-clock microseconds.

Threads: everything here runs on the caller's (control loop) thread. A UDP link is opened with
``receiver="caller"`` (see `comms.link`): `receive` reads the socket itself, so no receive thread
runs and the kernel's socket buffer is the queue (its drops are counted in the link stats);
``receiver=thread`` in the device URI restores the receive thread and its `queue_size` queue.

A UDP device URI without ``peer=`` means "bind here" (comms.uri), but ``udp://192.168.4.1:47000``
given for the device is the device's own address: when binding it fails because it is not an
address of this machine, the session binds any port and sends there instead
(``udp://0.0.0.0:0?peer=192.168.4.1:47000``), and `notice` says so. Only the station's device
link reads the URI this way; other links keep comms' meaning.
"""

from __future__ import annotations

import errno
import secrets
import time
from collections import Counter
from dataclasses import dataclass

from comms import Link, LinkError, LinkOpenError, UdpSpec, open_link, parse_uri
from comms.link import note_refused
from firmware_protocol.codec import (
    Codec,
    DecodeError,
    EncodeError,
    Frame,
    ReplayError,
    station_first_sequence,
)
from firmware_protocol.messages import Ack, Heartbeat, Hello, Identity, Nack, Reject
from firmware_protocol.timing import COMMAND_ATTEMPTS, COMMAND_RETRY_MS

STATION_SENDER_ID = 0
HELLO_RETRY_S = 0.5
SILENCE_S = 0.25
"""A bound session that hears nothing from the device this long sends Hello again: a rebooted
device has nowhere to send until it answers one. About 15 device frames (telemetry at 50 Hz,
heartbeat at 10 Hz): a reboot is known within about 0.3 s, and at 50 % loss 15 frames in a row
are lost by chance about once in ten minutes, costing a Hello and an Identity."""
_NOT_OURS = (errno.EADDRNOTAVAIL, errno.EADDRINUSE)
"""Bind failures that suggest the device's address was given as the station's."""


def _open_device_link(uri: str, queue_size: int, receiver: str) -> tuple[Link, str, str]:
    """(link, the URI it was opened with, a notice for the operator or ""): see the module
    docstring. A port in use gets the peer form in its error: the device may listen there."""
    try:
        return open_link(uri, queue_size=queue_size, receiver=receiver), uri, ""
    except LinkOpenError as exc:
        spec = parse_uri(uri)
        cause = exc.__cause__
        why = cause.errno if isinstance(cause, OSError) else None
        if not isinstance(spec, UdpSpec) or spec.peer is not None or why not in _NOT_OURS:
            raise
        v6 = ":" in spec.host
        peer = f"[{spec.host}]:{spec.port}" if v6 else f"{spec.host}:{spec.port}"
        query = f"peer={peer}" + (f"&receiver={spec.receiver}" if spec.receiver else "")
        as_peer = f"udp://{'[::]' if v6 else '0.0.0.0'}:0?{query}"
        if why == errno.EADDRINUSE:
            raise LinkOpenError(f"{exc}; if the device listens there, give {as_peer}") from exc
    notice = (
        f"{uri}: {peer} is not an address of this machine, so it is taken as the device's:"
        f" sending to it from {as_peer}"
    )
    return open_link(as_peer, queue_size=queue_size, receiver=receiver), as_peer, notice


@dataclass
class PendingCommand:
    message: object
    sequences: list[int]
    next_send_s: float
    attempts: int = 0


@dataclass(frozen=True)
class CommandOutcome:
    """A command's end: acked, nacked (reason name) or unanswered after every attempt."""

    name: str
    accepted: bool
    detail: str
    answered: bool = True
    """False when every attempt went unanswered (the command may still have arrived)."""


class DeviceSession:
    """See the module docstring."""

    def __init__(self, uri: str, key: bytes | None, queue_size: int = 1024) -> None:
        self.codec = Codec(
            STATION_SENDER_ID, key, first_sequence=station_first_sequence(time.time())
        )
        # A UDP device link is read by the control loop itself (receiver="caller"): every recv
        # is on this one thread, and a frame then skips the hand-over from a receive thread.
        receiver = "caller" if uri.startswith("udp://") else "thread"
        self.link, self.uri, self.notice = _open_device_link(uri, queue_size, receiver)
        self.identity: Identity | None = None
        self.refused: Counter[str] = Counter()
        self.nacks: Counter[str] = Counter()
        self.last_rx_s: float | None = None
        self._nonce = 0
        self._next_hello_s = 0.0
        self._pending: list[PendingCommand] = []
        self._last_peer_heartbeat: tuple[int, int, float] | None = None

    def close(self) -> None:
        self.link.close()

    def silence(self, waited_s: float) -> str | None:
        """Why nothing could fly, in the operator's words, when the device never identified
        itself in `waited_s` of Hellos; None once it has."""
        if self.identity is not None:
            return None
        return (
            f"no Identity from the device at {self.uri} within {waited_s:.1f} s:"
            " is it powered, on this network, and is the key right?"
        )

    @property
    def bound(self) -> bool:
        """Whether the session with the device's current boot exists (always on unsigned links,
        which have no sessions); until then only Hello may be sent."""
        return not self.codec.signed or self.codec.boot_id is not None

    # -- sending ---------------------------------------------------------------------------------
    def send(self, message: object) -> int | None:
        """Encode and send; returns the sequence, or None when the link refused the datagram."""
        sequence = self.codec.next_sequence
        data = self.codec.encode(message, timestamp_us=time.time_ns() // 1000)
        try:
            self.link.send(data)
        except LinkError as exc:
            self.refused[f"send failed: {type(exc).__name__}"] += 1
            return None
        return sequence

    def hello(self, now_s: float) -> None:
        self._nonce = secrets.randbits(32) or 1
        self._next_hello_s = now_s + HELLO_RETRY_S
        self.send(Hello(nonce=self._nonce))

    def heartbeat(self, now_s: float) -> None:
        """Heartbeat echoing the device's last one (so the device can measure the RTT too);
        nothing before the session exists."""
        if not self.bound:
            return
        echo = self._last_peer_heartbeat
        if echo is None:
            self.send(Heartbeat())
            return
        sequence, timestamp_us, received_s = echo
        held_us = max(0, round((now_s - received_s) * 1e6))
        self.send(
            Heartbeat(echo_sequence=sequence, echo_timestamp_us=timestamp_us, echo_delay_us=held_us)
        )

    def command(self, message: object, now_s: float) -> None:
        """Send a discrete command with retries (replaces a pending command of the same type)."""
        self._pending = [p for p in self._pending if type(p.message) is not type(message)]
        self._pending.append(PendingCommand(message, [], now_s))
        self.retry(now_s)

    def cancel(self, message_type: type) -> None:
        """Stop resending a command (e.g. a pending Abort once the operator resets)."""
        self._pending = [p for p in self._pending if type(p.message) is not message_type]

    def has_pending(self, message_type: type) -> bool:
        return any(type(p.message) is message_type for p in self._pending)

    def retry(self, now_s: float) -> list[CommandOutcome]:
        """(Re)send due commands; returns the ones that ran out of attempts. Hello as needed:
        until the session exists, and when a bound device falls silent."""
        expired = []
        for pending in list(self._pending):
            if now_s < pending.next_send_s or not self.bound:
                continue
            if pending.attempts >= COMMAND_ATTEMPTS:
                self._pending.remove(pending)
                name = type(pending.message).__name__
                detail = f"{name} unanswered after {COMMAND_ATTEMPTS} attempts"
                expired.append(CommandOutcome(name, False, detail, answered=False))
                continue
            sequence = self.send(pending.message)
            if sequence is not None:
                pending.sequences.append(sequence)
            pending.attempts += 1
            pending.next_send_s = now_s + COMMAND_RETRY_MS / 1000

        silent = self.last_rx_s is None or now_s - self.last_rx_s >= SILENCE_S
        if (self.identity is None or silent) and now_s >= self._next_hello_s:
            self.hello(now_s)
        return expired

    def send_setpoint(self, setpoint: object) -> None:
        if not self.bound:
            self.refused["setpoint before the session"] += 1
            return
        try:
            self.send(setpoint)
        except EncodeError as exc:  # the safety supervisor keeps values finite; say so if not
            self.refused[f"setpoint not encodable: {exc}"] += 1

    # -- receiving -------------------------------------------------------------------------------
    def receive(self, now_s: float) -> tuple[list[Frame], list[CommandOutcome]]:
        """Decode everything waiting; (frames, outcomes of commands answered by them)."""
        frames, outcomes = [], []
        data = self.link.recv(timeout=0)
        while data is not None:
            frame = self._decode(data, now_s)
            if frame is not None:
                self.last_rx_s = now_s
                message = frame.message
                if isinstance(message, Identity):
                    if not self._identified(message, now_s):
                        data = self.link.recv(timeout=0)
                        continue
                elif isinstance(message, Heartbeat):
                    h = frame.header
                    self._last_peer_heartbeat = (h.sequence, h.timestamp_us, now_s)
                    self._note_rtt(message)
                elif isinstance(message, Ack | Nack):
                    outcome = self._answered(message)
                    if outcome is not None:
                        outcomes.append(outcome)
                frames.append(frame)
            data = self.link.recv(timeout=0)
        return frames, outcomes

    def _identified(self, identity: Identity, now_s: float) -> bool:
        """Take an Identity answering our latest Hello: the session binds to its boot. Any other
        (the boot announcement, a recording) binds nothing and is not passed on; a boot id other
        than the session's prompts a Hello, which the device answers with its current one."""
        if not self._nonce or identity.hello_nonce != self._nonce:
            bound = self.identity.boot_id if self.identity is not None else None
            if identity.boot_id != bound and now_s >= self._next_hello_s:
                self.hello(now_s)
            return False
        self._nonce = 0  # one Identity per Hello: a replay of this one binds nothing more
        if self.codec.boot_id != identity.boot_id:
            self.codec.bind(identity.boot_id)
        self.identity = identity
        return True

    def _note_rtt(self, heartbeat: Heartbeat) -> None:
        try:
            self.link.stats.note_heartbeat(heartbeat, time.time_ns() // 1000)
        except ValueError:
            self.refused["heartbeat echo from the future"] += 1

    def _answered(self, answer: Ack | Nack) -> CommandOutcome | None:
        for pending in self._pending:
            if answer.command_seq in pending.sequences:
                self._pending.remove(pending)
                name = type(pending.message).__name__
                if isinstance(answer, Ack):
                    return CommandOutcome(name, True, f"{name} acknowledged")
                self.nacks[answer.reason.name] += 1
                return CommandOutcome(
                    name, False, f"{name} refused by the device: {answer.reason.name}"
                )
        if isinstance(answer, Nack):
            self.nacks[answer.reason.name] += 1
            return CommandOutcome("?", False, f"device refused a frame: {answer.reason.name}")
        return None

    def _decode(self, data: bytes, now_s: float) -> Frame | None:
        try:
            frame = self.codec.decode(data)
        except ReplayError as exc:
            rebooted = self.codec.accept_reboot(exc, self._nonce)
            if rebooted is None:
                self._count(exc)
                # Replayed-looking authentic frames: the device may have rebooted. Ask who it is.
                if now_s >= self._next_hello_s:
                    self.hello(now_s)
                return None
            frame = rebooted
        except DecodeError as exc:
            if exc.reason is Reject.BAD_TAG and not self.bound:
                # No session yet, so nothing after the Identity can verify: the device's frames
                # of the session our earlier Hello opened (a Hello resent before its Identity
                # came back). Dropped and counted, but not a rejection: the handshake's own race.
                self.refused["frame before the session"] += 1
                return None
            self._count(exc)
            if exc.reason is Reject.BAD_TAG and self.bound and now_s >= self._next_hello_s:
                # Authentic-looking but another session's: the device may have rebooted.
                self.hello(now_s)
            return None
        h = frame.header
        self.link.stats.note_sequence(h.sender_id, h.sequence)  # the raw link saw no header
        return frame

    def _count(self, exc: DecodeError) -> None:
        self.refused[exc.reason.name] += 1
        note_refused(self.link, exc)  # a replay's sequence still tells reorder from loss
