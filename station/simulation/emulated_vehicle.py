"""The emulated blimp as a child process, for `rgblimp fly` and tests: key, ports, start, stop.

`EmulatedVehicle` makes a fresh protocol key, picks free loopback ports for the station's mocap
and ground-truth receivers, starts `rgblimp device-emulator --realtime` (the same executable's
`python -m station.cli`, so it works wherever the package is installed) and reads its ready line.
`stop()` ends it with SIGTERM (then SIGKILL after a deadline). The station talks to it only over
the link (UDP, or Zenoh with `transport="zenoh"`), exactly as to the vehicle; it does not import
sim_device.

The child gets the key on its stdin (`--key -`), so no key file is ever written, and keeps that
pipe open: with `--exit-with-parent` it stops when the pipe ends, which is when this process
ends, however it ends. A `rgblimp fly` killed with SIGKILL takes its emulator with it (within
the emulator's 50 ms poll: docs/experiments.md, Station restarts and orphans) and leaves nothing
on disk.
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import signal
import socket
import subprocess
import sys
from typing import Any

from firmware_protocol.keys import generate_key, key_file_text
from station.common.errors import UserError

START_TIMEOUT_S = 30.0


def free_tcp_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free a moment ago (for a Zenoh listener)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind((host, 0))
        return sock.getsockname()[1]


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A port that was free a moment ago (the caller binds it next; retry on a lost race)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind((host, 0))
        return sock.getsockname()[1]


class EmulatedVehicle:
    """See the module docstring."""

    def __init__(self, *, wind: str = "calm", seed: int = 0, vehicle: str = "rgblimp-q",
                 extra_args: tuple[str, ...] = (), transport: str = "udp",
                 arena: str = "paper", rt_priority: int | None = None) -> None:  # fmt: skip
        if transport not in ("udp", "zenoh"):
            raise ValueError(f"transport {transport!r}; expected udp or zenoh")
        self.transport = transport
        self.wind = wind
        """The wind the emulator flies (a scenario name or a wind file's path)."""
        self.key = generate_key()
        self.mocap_port = free_udp_port()
        self.truth_port = free_udp_port()
        # Zenoh: the emulator's session listens on a free loopback TCP port, the station's
        # connects to it; a key prefix of its own so two emulated vehicles never mix.
        self.zenoh_port = free_tcp_port() if transport == "zenoh" else None
        self.zenoh_key = f"rgblimp/emulated-{os.getpid()}-{self.mocap_port}"
        listen = (
            "udp://127.0.0.1:0"
            if transport == "udp"
            else f"zenoh://?key={self.zenoh_key}&role=device&listen=tcp/127.0.0.1:{self.zenoh_port}"
        )
        args = [
            sys.executable, "-m", "station.cli", "device-emulator",
            "--listen", listen, "--key", "-", "--exit-with-parent", "--realtime",
            "--vehicle", vehicle, "--arena", arena, "--wind", wind, "--seed", str(seed),
            "--mocap", f"udp://127.0.0.1:0?peer=127.0.0.1:{self.mocap_port}",
            "--truth", f"udp://127.0.0.1:0?peer=127.0.0.1:{self.truth_port}",
            *extra_args,
        ]  # fmt: skip
        if rt_priority is not None:  # the device runs on its own processor; here, real-time
            args += ["--rt-priority", str(rt_priority)]
        self.proc = subprocess.Popen(
            args, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            text=True,
        )  # fmt: skip
        self._hand_key()
        self.ready = self._ready_line()

    def _hand_key(self) -> None:
        """Write the key file's text to the child's stdin and keep the pipe open (its end is
        the child's signal that this process is gone)."""
        stdin = self.proc.stdin
        if stdin is None:
            raise RuntimeError("the device emulator was started without its stdin pipe")
        with contextlib.suppress(BrokenPipeError):  # it ended already: its stderr says why
            stdin.write(key_file_text(self.key))
            stdin.flush()

    def _ready_line(self) -> dict[str, Any]:
        stdout = self.proc.stdout
        if stdout is None:
            raise RuntimeError("the device emulator was started without its stdout pipe")
        readable, _, _ = select.select([stdout], [], [], START_TIMEOUT_S)
        line = stdout.readline() if readable else ""
        try:
            ready = json.loads(line) if line else {}
        except ValueError:
            ready = {}
        if not ready.get("ready"):
            self.stop()
            err = self.stderr_text.strip().splitlines()
            raise UserError(
                "the device emulator did not start: " + (err[-1] if err else "no ready line")
            )
        return ready

    @property
    def device_uri(self) -> str:
        if self.transport == "zenoh":
            return f"zenoh://tcp/127.0.0.1:{self.zenoh_port}?key={self.zenoh_key}&role=station"
        return f"udp://127.0.0.1:0?peer=127.0.0.1:{self.ready['udp_port']}"

    @property
    def mocap_uri(self) -> str:
        return f"udp://127.0.0.1:{self.mocap_port}"

    @property
    def truth_uri(self) -> str:
        return f"udp://127.0.0.1:{self.truth_port}"

    @property
    def running(self) -> bool:
        return self.proc.poll() is None

    stderr_text = ""

    def stop(self, timeout: float = 10.0) -> dict[str, Any]:
        """End the child (idempotent); its final summary line, if it printed one."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        hung = False
        try:
            out, err = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            hung = True
            self.proc.kill()
            out, err = self.proc.communicate()
        except ValueError:  # already collected by an earlier stop
            out, err = "", ""
        self.stderr_text = self.stderr_text or err or ""
        summary: dict[str, Any] = {}
        for line in (out or "").splitlines():
            with contextlib.suppress(ValueError):
                record = json.loads(line)
                if record.get("stopped"):
                    summary = record
        if not summary and self.proc.returncode not in (None, 0):
            # It ended without its summary: keep why, for the report and the operator.
            last = self.stderr_text.strip().splitlines()
            if hung:
                why = f"did not stop within {timeout:g} s of SIGTERM; killed"
            elif self.proc.returncode == -signal.SIGTERM:
                why = "ended by SIGTERM before it reported (the signal itself ended it)"
            else:
                why = last[-1] if last else f"exit code {self.proc.returncode}"
            summary = {"error": why}
        if self.proc.returncode not in (None, 0):
            summary.setdefault("exit_code", self.proc.returncode)
        return summary

    def __enter__(self) -> EmulatedVehicle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
