"""A minimal station-side session for tests, and the emulator child process it talks to.

`DeviceClient` is a Codec plus a raw Link: it sends Hello/Heartbeat/Setpoint/commands, decodes
what the device sends on the caller's thread (so it sees replay refusals and can accept a
rebooted device's Identity answering its Hello), and keeps every decoded frame in order. On a
signed link it must `hello()` and take the `identity(nonce)` answering it before anything else:
that binds it to the device boot's session.

`EmulatorProcess` runs `python -m station.cli device-emulator ...` as a separate process, reads
its ready line, drives the lockstep protocol (sim_device/runner.py) and always ends the process.
"""

from __future__ import annotations

import json
import os
import secrets
import select
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

from comms import open_link
from firmware_protocol.codec import Codec, DecodeError, Frame, ReplayError, station_first_sequence
from firmware_protocol.messages import Ack, Hello, Identity, Nack, Telemetry

ROOT = Path(__file__).resolve().parents[2]
START_TIMEOUT_S = 30.0


class DeviceClient:
    """Station side of the device link (see the module docstring)."""

    def __init__(self, uri: str, key: bytes | None, sender_id: int = 0) -> None:
        self.codec = Codec(sender_id, key, first_sequence=station_first_sequence(time.time()))
        self.link = open_link(uri, queue_size=4096)
        self.sent = 0
        self.frames: list[Frame] = []
        self.refused: Counter[str] = Counter()
        self._nonce = 0

    def close(self) -> None:
        self.link.close()

    def __enter__(self) -> DeviceClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- sending ---------------------------------------------------------------------------------
    def encode(self, message: Any) -> bytes:
        return self.codec.encode(message, timestamp_us=time.time_ns() // 1000)

    def send(self, message: Any) -> int:
        """Send `message`; returns the frame's sequence number."""
        sequence = self.codec.next_sequence
        self.send_raw(self.encode(message))
        return sequence

    def send_raw(self, data: bytes) -> None:
        self.link.send(data)
        self.sent += 1

    def connect(self, timeout: float = 5.0) -> Identity:
        """The session handshake on the wall clock (a device running in real time): Hello,
        again every 0.5 s until the Identity answering it arrives."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                return self.identity(self.hello(), timeout=0.5)
            except AssertionError:
                if time.monotonic() > deadline:
                    raise

    def hello(self) -> int:
        self._nonce = secrets.randbits(32) or 1
        self.send(Hello(nonce=self._nonce))
        return self._nonce

    # -- receiving -------------------------------------------------------------------------------
    def poll(self, timeout: float = 0.0) -> list[Frame]:
        """Decode what arrived (waiting up to `timeout` s for the first datagram)."""
        new = []
        data = self.link.recv(timeout=timeout)
        while data is not None:
            frame = self._decode(data)
            if frame is not None:
                new.append(frame)
            data = self.link.recv(timeout=0)
        self.frames += new
        return new

    def _decode(self, data: bytes) -> Frame | None:
        try:
            return self.codec.decode(data)
        except ReplayError as exc:
            frame = self.codec.accept_reboot(exc, self._nonce)
            if frame is None:
                self.refused[exc.reason.name] += 1
            return frame
        except DecodeError as exc:
            self.refused[exc.reason.name] += 1
            return None

    def wait_for(self, predicate, timeout: float = 5.0, what: str = "frame") -> Frame:
        """The first newly received frame satisfying `predicate(frame)`."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for frame in self.poll(timeout=0.02):
                if predicate(frame):
                    return frame
        raise AssertionError(f"no {what} within {timeout} s (refused: {dict(self.refused)})")

    def answer_to(self, sequence: int, timeout: float = 5.0) -> Ack | Nack:
        frame = self.wait_for(
            lambda f: isinstance(f.message, Ack | Nack) and f.message.command_seq == sequence,
            timeout,
            f"Ack/Nack for command {sequence}",
        )
        return frame.message

    def telemetry(self) -> list[Frame]:
        return [f for f in self.frames if isinstance(f.message, Telemetry)]

    def identity(self, nonce: int, timeout: float = 5.0) -> Identity:
        """The Identity answering Hello(nonce); the client then speaks that boot's session, as
        the station does (firmware_protocol/session.py)."""
        frame = self.wait_for(
            lambda f: isinstance(f.message, Identity) and f.message.hello_nonce == nonce,
            timeout,
            "Identity",
        )
        self.codec.bind(frame.message.boot_id)
        return frame.message


class EmulatorProcess:
    """`rgblimp device-emulator` in a child process (see the module docstring)."""

    def __init__(self, *args: str) -> None:
        self.args = args
        self.lockstep = "--lockstep" in args
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "station.cli", "device-emulator", *args],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
        )
        self.ready = self._line(START_TIMEOUT_S)
        if not self.ready.get("ready"):
            self.kill()
            raise RuntimeError(f"emulator did not start: {self.ready} {self.proc.stderr.read()}")
        self.last: dict[str, Any] = {}

    @property
    def port(self) -> int:
        return self.ready["udp_port"]

    def _line(self, timeout: float) -> dict[str, Any]:
        readable, _, _ = select.select([self.proc.stdout], [], [], timeout)
        line = self.proc.stdout.readline() if readable else ""
        if not line:
            return {"eof": True}
        return json.loads(line)

    def request(self, **request: Any) -> dict[str, Any]:
        self.proc.stdin.write(json.dumps(request) + "\n")
        self.proc.stdin.flush()
        answer = self._line(20.0)
        if "error" in answer or answer.get("eof"):
            raise AssertionError(f"lockstep request {request} failed: {answer}")
        self.last = answer
        return answer

    def step(self, client: DeviceClient, dt_ms: float) -> dict[str, Any]:
        """Advance emulator time by dt_ms after the device has everything `client` sent."""
        return self.request(op="step", dt_ms=dt_ms, after_datagrams=client.sent)

    def stop(self, timeout: float = 20.0) -> tuple[int, dict[str, Any]]:
        """End the process (quit in lockstep, SIGTERM otherwise); (exit code, final summary)."""
        if self.proc.poll() is None:
            if self.lockstep:
                self.proc.stdin.write(json.dumps({"op": "quit"}) + "\n")
                self.proc.stdin.flush()
            else:
                self.proc.send_signal(signal.SIGTERM)
        out, err = self.proc.communicate(timeout=timeout)
        lines = [json.loads(line) for line in out.splitlines() if line.strip()]
        summary = next((line for line in reversed(lines) if line.get("stopped")), {})
        return self.proc.returncode, {**summary, "stderr": err}

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.communicate()

    def cpu_seconds(self) -> float:
        """User + system CPU time of the process so far, from /proc/<pid>/stat."""
        with open(f"/proc/{self.proc.pid}/stat") as handle:
            fields = handle.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
