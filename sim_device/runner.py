"""The two shells around `Emulator`: the wall clock (hardware-in-the-loop) and lockstep.

Real time (`run_realtime`): emulator time is the monotonic clock since start. The loop waits on the
device link until the next event is due, hands each datagram to the emulator at the moment it
was collected and runs the events on time. `stop()` is polled at least every 50 ms; `InputEnd`
makes one that notices the end of stdin, so an emulator started with a pipe for its stdin stops
when the process holding the pipe's other end ends, however it ends (`--exit-with-parent`).

Lockstep (`run_lockstep`): emulator time moves only when the controlling test says so, through a
line protocol on the process's stdin/stdout (test-only; the firmware protocol is untouched):

    -> {"op": "step", "dt_ms": 20, "after_datagrams": 7}
       Wait (at most 5 s of wall time) until 7 datagrams have arrived on the device link since
       start (authentic or refused: every datagram the client sent so far), hand them to the
       firmware at the current time, then advance emulator time by dt_ms, running every event
       (ticks, telemetry, mocap, truth) on the way; all output is sent before the answer.
    <- {"t_us": ..., "uptime_us": ..., "boot_id": ..., "state": "ARMED", "datagrams": 7}
    -> {"op": "reboot"}       power-cycle the firmware now; answer as for step
    -> {"op": "quit"}         answer {"quit": true} and stop
    A malformed request is answered {"error": "..."} and changes nothing.

The "after_datagrams" barrier makes lockstep exact over a real socket: a frame the client sent
before asking for a step is always processed at the start of that step, never a step late.
"""

from __future__ import annotations

import json
import math
import os
import select
import time
from collections.abc import Callable
from typing import Any, TextIO

from comms import Link
from sim_device.emulator import Emulator

BARRIER_TIMEOUT_S = 5.0
POLL_S = 0.05


class DeviceInbox:
    """Counts what the device link delivered to the emulator (authentic + refused)."""

    def __init__(self, emulator: Emulator, link: Link) -> None:
        self.emulator = emulator
        self.link = link
        self.collected = 0

    @property
    def datagrams(self) -> int:
        gate = self.emulator.gate
        return self.collected + (gate.refused_total if gate is not None else 0)

    def collect(self, timeout: float, t_us: Callable[[], int]) -> bool:
        """Hand at most one datagram to the emulator, waiting up to `timeout` s for it."""
        item = self.link.recv(timeout=timeout)
        if item is None:
            return False
        self.collected += 1
        self.emulator.receive(item.data, t_us())
        return True


class InputEnd:
    """Whether the file `fd` (stdin) has reached its end, looked at no more often than every
    `every_s` seconds (a zero-timeout select, then a read). The kernel closes every descriptor
    of a process that ends, SIGKILL included, so a parent holding the write end of a child's
    stdin pipe is gone exactly when the child reads the end; a pipe that ended before the child
    looked reads as ended too (no race at start, unlike comparing `os.getppid()` with its first
    value). Whatever else arrives is read and dropped."""

    def __init__(
        self, fd: int, every_s: float = POLL_S, clock: Callable[[], float] = time.monotonic
    ):
        self.fd = fd
        self.every_s = every_s
        self._clock = clock
        self._next_s = -math.inf
        self.ended = False

    def __call__(self) -> bool:
        now = self._clock()
        if self.ended or now < self._next_s:
            return self.ended
        self._next_s = now + self.every_s
        readable, _, _ = select.select([self.fd], [], [], 0)
        if readable and not os.read(self.fd, 4096):
            self.ended = True
        return self.ended


def run_realtime(
    emulator: Emulator,
    link: Link,
    stop: Callable[[], bool],
    clock: Callable[[], float] = time.monotonic,
) -> dict[str, Any]:
    """Run on the wall clock until `stop()`; returns timing figures for the exit report."""
    inbox = DeviceInbox(emulator, link)
    start = clock()

    def now_us() -> int:
        return round((clock() - start) * 1e6)

    worst_lag_us = 0
    while not stop():
        due_us = emulator.next_event_us()
        wait_s = min(POLL_S, max(0.0, (due_us - now_us()) / 1e6))
        if inbox.collect(wait_s, now_us):
            continue
        t = now_us()
        if t >= due_us:
            worst_lag_us = max(worst_lag_us, t - due_us)
        emulator.advance_to(t)
    return {"datagrams": inbox.datagrams, "worst_event_lag_ms": worst_lag_us / 1000}


def run_lockstep(
    emulator: Emulator,
    link: Link,
    stop: Callable[[], bool],
    requests: TextIO,
    answers: TextIO,
) -> dict[str, Any]:
    """Serve the lockstep line protocol until quit, end of input or `stop()`."""
    inbox = DeviceInbox(emulator, link)
    pending = b""
    fd = requests.fileno()
    while not stop():
        readable, _, _ = select.select([fd], [], [], POLL_S)
        if not readable:
            continue
        chunk = os.read(fd, 65536)
        if not chunk:
            break
        pending += chunk
        *lines, pending = pending.split(b"\n")
        for line in lines:
            if not line.strip():
                continue
            answer = _serve(emulator, inbox, line)
            answers.write(json.dumps(answer) + "\n")
            answers.flush()
            if answer.get("quit"):
                return {"datagrams": inbox.datagrams}
    return {"datagrams": inbox.datagrams}


def _serve(emulator: Emulator, inbox: DeviceInbox, line: bytes) -> dict[str, Any]:
    try:
        request = json.loads(line)
        op = request["op"]
    except (ValueError, KeyError, TypeError):
        return {"error": f"expected a JSON object with 'op', got {line[:80]!r}"}
    if op == "quit":
        return {"quit": True}
    if op == "reboot":
        emulator.reboot()
        return _status(emulator, inbox)
    if op != "step":
        return {"error": f"unknown op {op!r}; expected step, reboot or quit"}
    dt_ms = request.get("dt_ms", 0)
    expected = request.get("after_datagrams", 0)
    if not isinstance(dt_ms, int | float) or dt_ms < 0 or not isinstance(expected, int):
        return {"error": "step needs dt_ms ≥ 0 and an integer after_datagrams"}
    deadline = time.monotonic() + BARRIER_TIMEOUT_S
    while inbox.datagrams < expected or inbox.link.pending():
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return {"error": f"only {inbox.datagrams} of {expected} datagrams arrived in time"}
        inbox.collect(min(remaining, POLL_S), lambda: emulator.t_us)
    emulator.advance_to(emulator.t_us + round(dt_ms * 1000))
    return _status(emulator, inbox)


def _status(emulator: Emulator, inbox: DeviceInbox) -> dict[str, Any]:
    return {
        "t_us": emulator.t_us,
        "uptime_us": emulator.uptime_us,
        "boot_id": emulator.firmware.boot_id,
        "state": emulator.firmware.state.name,
        "datagrams": inbox.datagrams,
    }
