"""Vicon, OptiTrack, Qualisys, VRPN (and a mock) through the field's `motioncapture` library.

    mocap://SYSTEM?host=HOST&body=NAME[&rate_hz=HZ][&timeout=S][&stall=S][&up=z|y]
        [&forward=x|-x|y|-y|z|-z][&LIBRARY_OPTION=VALUE ...]

SYSTEM is one of the library's back ends in its PyPI wheel: vicon, optitrack, qualisys, vrpn and
mock (IMRCLab's libmotioncapture, which Crazyswarm2 uses; `pip install 'rgblimp-station[mocap]'`).
- host: the mocap server's address (the library's `hostname`; not used by mock).
- body: the rigid body's name as the mocap software shows it (Vicon's subject, Motive's asset,
  QTM's 6DOF body, VRPN's tracker).
- rate_hz: the system's frame rate (readiness wants the received rate within half to twice it);
  default the mock's `frequency`, 120 for optitrack, else 100.
- timeout: seconds the connection may take (default 5); then the start is refused naming the
  system and the address.
- stall: seconds without a frame after which the stream is reported stalled (default 0.25).
- up, forward: the system's up axis and the axis along the arena's +x (the adapter's
  `axes_to_zup`, station/mocap/adapter.py); default z and x (Vicon and Qualisys stream z-up; set
  Motive's streaming up axis to Z, or give up=y).
- library options, passed through as the library reads them: mock `rigid_bodies`
  ("name(x,y,z,qw,qx,qy,qz);...": note the scalar FIRST), `frequency` (Hz, integer),
  `pointcloud`; optitrack `interface_ip`, `port_command`; qualisys `port`, `enable_objects`,
  `enable_pointcloud`; vicon `enable_objects`.

Why a child process (station/mocap/library_worker.py) and not a thread: the library's `connect`
holds the GIL while it blocks (its Python binding releases it only in `waitForNextFrame`), and
Vicon's and OptiTrack's `connect` loop until a server answers: a thread calling it freezes the
whole station, its timeout included (docs/experiments.md, Mocap through the motioncapture
library). The child blocks alone; the station kills it on a timeout
or on `close`. Its frames come back as JSON lines on a pipe, read by one thread here that stamps
them with the station's clock on arrival and queues them; `read`/`poll`/`problems`/`close` run on
the caller's thread.

`problems(t_s)` says in words what keeps the vehicle from arming (the runtime's readiness holds):
no frame for `stall` s (a stalled stream), frames without the body (a missing body, naming the
bodies the stream has), the worker gone. A frame without the body counts as `untracked`, a
non-finite pose as `malformed`, as for every source.
"""

from __future__ import annotations

import contextlib
import importlib.util
import json
import math
import select
import subprocess
import sys
import tempfile
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any
from urllib.parse import parse_qsl, urlsplit

from station.common.errors import UserError
from station.mocap.adapter import MocapSample, axes_to_zup, zup_pose
from station.mocap.base import PollingSource

SCHEME = "mocap"
INSTALL = "pip install 'rgblimp-station[mocap]' (or pip install motioncapture)"
LIBRARY_OPTIONS = {
    "mock": {"rigid_bodies", "frequency", "pointcloud"},
    "vicon": {"enable_objects"},
    "optitrack": {"interface_ip", "port_command"},
    "qualisys": {"port", "enable_objects", "enable_pointcloud"},
    "vrpn": set(),
}
"""The library's back ends in its PyPI wheel, and the options each reads."""
DEFAULT_RATE_HZ = {"optitrack": 120.0}
STATION_OPTIONS = {"host", "body", "rate_hz", "timeout", "stall", "up", "forward"}
_STOP_WAIT_S = 0.5


@dataclass(frozen=True)
class LibraryOptions:
    system: str
    host: str
    body: str
    rate_hz: float
    timeout_s: float
    stall_s: float
    up: str
    forward: str
    cfg: dict[str, str]
    """What the library's connect takes (hostname and the pass-through options)."""

    @property
    def where(self) -> str:
        return "the mock" if self.system == "mock" else f"the {self.system} server at {self.host}"


def _float(uri: str, key: str, text: str, low: float, high: float) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not low < value <= high:
        raise UserError(f"--mocap {uri}: {key}={text!r}, expected a number in ({low}, {high}]")
    return value


def parse_library_uri(uri: str) -> LibraryOptions:
    """The options of a mocap:// URI; UserError naming the URI, the key and what was expected."""
    parts = urlsplit(uri)
    system = parts.netloc
    if parts.scheme != SCHEME or system not in LIBRARY_OPTIONS:
        raise UserError(
            f"--mocap {uri}: expected mocap://SYSTEM?host=HOST&body=NAME with SYSTEM one of"
            f" {', '.join(sorted(LIBRARY_OPTIONS))}"
        )
    if parts.path not in ("", "/"):
        raise UserError(f"--mocap {uri}: unexpected path {parts.path!r}; options go after '?'")
    query = dict(parse_qsl(parts.query, keep_blank_values=True))
    known = STATION_OPTIONS | LIBRARY_OPTIONS[system]
    unknown = set(query) - known
    if unknown:
        raise UserError(
            f"--mocap {uri}: unknown option {sorted(unknown)} for {system}; known {sorted(known)}"
        )
    body = query.get("body", "")
    if not body:
        raise UserError(f"--mocap {uri}: body=NAME (the rigid body's name) is required")
    host = query.get("host", "")
    if system != "mock" and not host:
        raise UserError(f"--mocap {uri}: host=ADDRESS (the {system} server) is required")
    cfg = {k: v for k, v in query.items() if k in LIBRARY_OPTIONS[system]}
    if host:
        cfg["hostname"] = host
    if system == "mock":
        frequency = query.get("frequency", "100")
        if not frequency.isdigit() or not 1 <= int(frequency) <= 1000:
            raise UserError(f"--mocap {uri}: frequency={frequency!r}, expected 1..1000 (Hz)")
        default_rate = float(frequency)
    else:
        default_rate = DEFAULT_RATE_HZ.get(system, 100.0)
    try:
        axes_to_zup(query.get("up", "z"), query.get("forward", "x"))
    except ValueError as exc:
        raise UserError(f"--mocap {uri}: {exc}") from None
    return LibraryOptions(
        system=system,
        host=host,
        body=body,
        rate_hz=_float(uri, "rate_hz", query.get("rate_hz", str(default_rate)), 0, 1000),
        timeout_s=_float(uri, "timeout", query.get("timeout", "5"), 0, 60),
        stall_s=_float(uri, "stall", query.get("stall", "0.25"), 0, 10),
        up=query.get("up", "z"),
        forward=query.get("forward", "x"),
        cfg=cfg,
    )


def library_available() -> bool:
    return importlib.util.find_spec("motioncapture") is not None


class LibraryStream(PollingSource):
    """Samples of one rigid body from the `motioncapture` library (a `MocapSource`)."""

    def __init__(
        self,
        uri: str,
        *,
        clock: Callable[[], float] = time.monotonic,
        queue_size: int = 1024,
    ) -> None:
        self.options = o = parse_library_uri(uri)
        if not library_available():
            raise UserError(f"--mocap {uri}: the motioncapture library is not installed; {INSTALL}")
        self.uri = uri
        self._clock = clock
        self._m = axes_to_zup(o.up, o.forward)
        self.malformed = 0
        """Frames whose pose of the body was not finite."""
        self.untracked = 0
        """Frames without the body (the system lost it, or has no body of that name)."""
        self.stalls = 0
        """How often the stream was found stalled (no frame for `stall` s)."""
        self.frames = 0
        self.bodies: tuple[str, ...] = ()
        """The bodies of the last frame that lacked ours."""
        self._queue: deque[MocapSample] = deque(maxlen=queue_size)
        self._ready = threading.Condition()
        self._last_frame_s: float | None = None
        self._last_body_s: float | None = None
        self._stalled = False
        self._ended = ""
        self._connected_s = math.nan
        self._stderr = tempfile.TemporaryFile(mode="w+")  # noqa: SIM115 - closed by close()
        """The worker's stderr (a file, not a pipe: a chatty library must never block on it)."""
        self._process = subprocess.Popen(
            [sys.executable, "-m", "station.mocap.library_worker"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self._stderr,
            text=True,
            bufsize=1,
        )
        self.worker_pid = self._process.pid
        self._reader: threading.Thread | None = None
        try:
            self._connect()
        except BaseException:
            self.close()
            raise

    @property
    def nominal_rate_hz(self) -> float:
        return self.options.rate_hz

    def _connect(self) -> None:
        o, p = self.options, self._process
        if p.stdin is None or p.stdout is None:
            raise RuntimeError("the motioncapture worker has no pipes")
        p.stdin.write(json.dumps({"system": o.system, "cfg": o.cfg, "body": o.body}) + "\n")
        p.stdin.flush()
        started = self._clock()
        deadline = started + o.timeout_s
        while (remaining := deadline - self._clock()) > 0:
            if not select.select([p.stdout], [], [], remaining)[0]:
                break
            line = p.stdout.readline()
            if not line:
                why = self._stderr_tail()
                raise UserError(f"--mocap {self.uri}: the motioncapture worker stopped: {why}")
            message = json.loads(line)
            if "error" in message:
                raise UserError(
                    f"--mocap {self.uri}: the library could not connect to {o.where}:"
                    f" {message['error']}"
                )
            if message.get("connected"):
                self._connected_s = self._clock()
                self._reader = threading.Thread(
                    target=self._receive, name="mocap-library-rx", daemon=True
                )
                self._reader.start()
                return
        raise UserError(
            f"--mocap {self.uri}: no connection to {o.where} within {o.timeout_s:g} s (is the"
            " mocap software running and streaming, is the address right and reachable?)"
        )

    def _stderr_tail(self) -> str:
        p = self._process
        with contextlib.suppress(subprocess.TimeoutExpired):
            p.wait(timeout=_STOP_WAIT_S)
        self._stderr.seek(0)
        text = self._stderr.read()
        lines = [line for line in text.strip().splitlines() if line.strip()]
        return lines[-1] if lines else f"exit status {p.returncode}"

    def _receive(self) -> None:
        """The reader thread: each line of the worker, stamped on arrival, into the queue."""
        stdout = self._process.stdout
        if stdout is None:
            return
        for line in stdout:
            now = self._clock()
            try:
                message = json.loads(line)
            except ValueError:
                self.malformed += 1
                continue
            if "error" in message:
                self._ended = f"the motioncapture library stopped: {message['error']}"
                break
            self._frame(message, now)
        with self._ready:
            if not self._ended:
                self._ended = "the motioncapture worker stopped"
            self._ready.notify_all()

    def _frame(self, message: dict[str, Any], now: float) -> None:
        self.frames += 1
        self._last_frame_s = now
        if "bodies" in message:
            self.untracked += 1
            self.bodies = tuple(message["bodies"])
            return
        p, q = message["p"], message["q"]
        if not all(math.isfinite(v) for v in (*p, *q)) or not any(q):
            self.malformed += 1
            return
        position, quaternion = zup_pose(self._m, tuple(p), tuple(q))
        sample = MocapSample(
            frame_number=int(message["n"]),
            capture_time_s=float(message["t"]),
            receive_time_s=now,
            position_zup_m=position,
            quaternion_xyzw=quaternion,
        )
        with self._ready:
            self._last_body_s = now
            self._queue.append(sample)
            self._ready.notify_all()

    def read(self, timeout: float | None = 0.0) -> MocapSample | None:
        """The next sample of our body, waiting up to `timeout` s; None when none came."""
        with self._ready:
            if not self._queue and timeout != 0.0:
                self._ready.wait_for(lambda: bool(self._queue) or bool(self._ended), timeout)
            return self._queue.popleft() if self._queue else None

    def problems(self, t_s: float) -> list[str]:
        """Why this stream must not be flown on now, in words (empty when it is healthy)."""
        o = self.options
        if self._ended:
            return [f"mocap: {self._ended} ({o.where})"]
        last = self._last_frame_s
        since = self._connected_s if last is None else last
        quiet_s = t_s - since
        if quiet_s > o.stall_s:
            if not self._stalled:
                self._stalled = True
                self.stalls += 1
            what = "no frame yet" if last is None else "no frame"
            return [f"mocap stalled: {what} from {o.where} for {quiet_s:.2f} s"]
        self._stalled = False
        body_s = self._last_body_s
        if last is not None and (body_s is None or last - body_s > o.stall_s):
            has = ", ".join(self.bodies) or "no bodies"
            return [f"mocap: rigid body {o.body!r} not in the stream from {o.where} (has: {has})"]
        return []

    def close(self) -> None:
        p = self._process
        with contextlib.suppress(OSError, ValueError):
            if p.stdin is not None:
                p.stdin.close()
        if p.poll() is None:
            p.terminate()
            try:
                p.wait(timeout=_STOP_WAIT_S)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        if self._reader is not None:
            self._reader.join(timeout=_STOP_WAIT_S)
        for stream in (p.stdout, self._stderr):
            with contextlib.suppress(OSError, ValueError):
                if stream is not None:
                    stream.close()
