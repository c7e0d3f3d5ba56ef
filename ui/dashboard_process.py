"""The live dashboard in a process of its own, fed by the station's snapshots over a socket.

    dashboard = DashboardProcess(runtime, port=8080, controllers=OPERATOR_CHOICES, wind="calm")
    dashboard.start()   # the child serves viser; UserError if it cannot (a port in use)
    print(dashboard.url)
    ...
    dashboard.stop()

Why a process: in the station's process the dashboard's update thread and viser's serialisation
and websocket threads share Python's GIL with the control loop, and under `--rt-priority` that
alone put the loop's tick lateness p99 0.5 to 1.6 ms above the same flight without a dashboard
(docs/experiments.md, Dashboard cost). Here the station keeps one thread, "dashboard-bridge",
that at the dashboard's update rate pickles `station.snapshot()` (a frozen StationSnapshot, only
when the loop has published a new one; its new tick rows only, and its trail at 5 Hz: `thin`)
onto a Unix socket pair, and submits the intents that come back (`station.submit`); everything
else (ui/dashboard.py's Dashboard, its update thread, viser) runs in the child, `python -m
ui.dashboard_child FD`, against `RemoteStation`, which answers `snapshot()` with the newest
snapshot received and sends `submit()`'s intents (and "Fly again", ui/controls.py's
Simulation) back. After an intent the bridge sends every new snapshot for FAST_FOR_S (the
loop's 40 Hz), as the in-process dashboard redraws fast then, so ABORTED is drawn as soon.

A child started with subprocess (a fresh interpreter, as multiprocessing's "spawn" would give,
never a fork of the threaded station) rather than with multiprocessing: spawn would import the
station's `__main__` (the whole CLI) in the child as well, and its command line names no module,
where `python -m ui.dashboard_child` is found by name (tests/integration look for orphans so).

Lifetimes: the child ends when the station stops it (`stop`: "stop", then SIGKILL if it has not
gone in STOP_TIMEOUT_S), and when the station dies however it dies: its end of the socket
closes, the child reads end of file (and, should anything else keep the socket open, its parent
pid changes) and exits. When the child dies, the station flies on: the bridge says "dashboard
process died (exit code N)" on stderr and, where the station has `note` (StationRuntime), in its
events, counted as "dashboard deaths"; Abort stays on Ctrl-C, which stops the station and leaves
the device safe, as without a dashboard. The child is not restarted.

Priorities: the child puts itself back to SCHED_OTHER before it imports anything
(ui/dashboard_child.py): under `--rt-priority` it is the thing the loop must not notice. The
price, measured: its viser handles a click at ordinary priority, a few ms later at the median
on a loaded machine than the real-time in-process one did. It ignores SIGINT, so an operator's
Ctrl-C reaches the station, which stops it in order.

Threads: in the station, "dashboard-bridge" only (its CPU time `bridge_cpu_s`; the pickling and
sending `send_cpu_s`, `send_s` over `sends`). In the child, the main thread reads the socket;
viser's and the update thread are the Dashboard's; sending is locked (viser's callback threads
send intents).

The figures `rgblimp bench-dashboard` reads of an in-process Dashboard (`cpu_s`, `wall_s`,
`updates`, `plots.draws`, `update_errors`) come from the child's last report (`refresh()` asks
for a fresh one), with the child's own CPU (`process_cpu_s`) and its threads' (`threads_cpu_s`).
"""

from __future__ import annotations

import contextlib
import math
import os
import pickle
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import replace
from multiprocessing.connection import Connection
from types import SimpleNamespace
from typing import Any

from station.common.cpu_time import stat_cpu_s
from station.common.errors import UserError
from station.runtime.flight_state import Intent
from station.runtime.priority import ordinary_priority
from station.runtime.snapshot import RECENT_TICKS, StationSnapshot, TickRow
from ui.controls import Simulation

FAST_PERIOD_S = 0.005
FAST_FOR_S = 0.3
"""After an intent, how often and how long the bridge looks for a new snapshot to send (the
child's Dashboard redraws every 5 ms for 0.3 s then: ui/dashboard.py)."""
START_TIMEOUT_S = 60.0
"""How long the child may take to import viser and serve (a loaded 2-core machine: seconds)."""
STOP_TIMEOUT_S = 5.0
REPORT_TIMEOUT_S = 5.0
DEATHS = "dashboard deaths"


TRAIL_EVERY = 3
"""The trail goes with every this many snapshots sent (5 Hz at 15 Hz: the scene redraws it no
more often, ui/scene.py); the others leave it out."""


def _dumps(message: tuple) -> bytes:
    return pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)


def thin(
    snap: StationSnapshot, last: StationSnapshot | None, sent: int
) -> tuple[StationSnapshot, bool, bool]:
    """What the bridge sends of `snap` after `last` (the previous one sent), with whether its
    rows are all of them and whether it has the trail: only the tick rows newer than `last`'s
    (about 3 of 40) and the 800-point trail every TRAIL_EVERY sends, since those two are most of
    a snapshot's pickling, done under the station's GIL (about 120 of 160 µs here); everything
    whole when the station was restarted (`fly --manual`: time and trail start again)."""
    if last is None or snap.t_s < last.t_s or snap.trail_count < last.trail_count:
        return snap, True, True
    newest = last.recent_ticks[-1].t_s if last.recent_ticks else -math.inf
    rows = tuple(row for row in snap.recent_ticks if row.t_s > newest)
    with_trail = sent % TRAIL_EVERY == 0
    trail = snap.trail_ned_m if with_trail else ()
    return replace(snap, recent_ticks=rows, trail_ned_m=trail), False, with_trail


REPORT: dict[str, Any] = {
    "cpu_s": 0.0, "wall_s": 0.0, "updates": 0, "draws": 0, "update_errors": 0,
    "last_update_error": "", "process_cpu_s": 0.0, "threads_cpu_s": {}, "cancelled": 0,
    "handovers": [],
}  # fmt: skip
"""The child's figures (`DashboardProcess.report`, as of its last report), as before its first:
its Dashboard's update thread's CPU and wall time (`Dashboard.cpu_s`, `wall_s`), its full
updates, plot redraws (`TimePlots.draws`) and update errors; the whole child's CPU time (user +
system, os.times) and each of its threads' by name (viser's, the update thread, the main thread
reading the socket); its Controls' cancelled confirmations and changes of control."""


def _report_of(figures: dict[str, Any]) -> SimpleNamespace:
    return SimpleNamespace(**{**REPORT, **figures})


REPORTED = ("cpu_s", "wall_s", "updates", "update_errors", "last_update_error")
"""The Dashboard's figures a DashboardProcess answers by the same names, from its report."""
OPTIONS = ("host", "port", "controllers", "wind", "arena", "update_hz", "simulation", "plot_hz")
"""The Dashboard's keywords a DashboardProcess takes (not `replay`: a replay stays in process,
it has no control loop to disturb)."""


class DashboardProcess:
    """See the module docstring. `options`: ui/dashboard.py's Dashboard's keywords (OPTIONS);
    `say`: where the station's words about its dashboard go (stderr)."""

    def __init__(
        self, station: Any, *, say: Callable[[str], None] | None = None, **options: Any
    ) -> None:
        unknown = set(options) - set(OPTIONS)
        if unknown:
            raise TypeError(f"DashboardProcess: not a dashboard option: {sorted(unknown)}")
        self.station = station
        self.host, self.port = options.get("host", "127.0.0.1"), options.get("port", 8080)
        self.update_hz = options.get("update_hz", 15.0)
        self.simulation: Simulation | None = options.get("simulation")
        self._say = say or (lambda text: print(f"rgblimp: {text}", file=sys.stderr, flush=True))
        config = getattr(station, "config", None)
        sim = self.simulation
        self._settings = {
            **options, "host": self.host, "port": self.port,
            "params": getattr(station, "params", None),
            "limits": getattr(config, "limits", None),
            "wind_map": getattr(config, "wind_map", None),
            "simulation": None if sim is None else (sim.winds, sim.wind),
        }  # fmt: skip
        self.report = _report_of({})
        self.died: str | None = None
        """Why the child is gone while the station ran ("dashboard process died ..."), else None."""
        self.sends = 0
        self.send_s = 0.0
        """Wall time the bridge spent pickling and sending snapshots (waits for the GIL and
        the CPU included)."""
        self.send_cpu_s = 0.0
        """The bridge thread's CPU time in them: the station's cost per update."""
        self.bridge_cpu_s = 0.0
        self.bridge_wall_s = 0.0
        self.intents = 0
        self.crossing_ms: list[float] = []
        """Per intent, from the child's `submit` to the station's (CLOCK_MONOTONIC, one clock
        for every process): the cost of the process boundary to an Abort."""
        self._proc: subprocess.Popen | None = None
        self._conn: Connection | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._stopping = False
        self._want_report = threading.Event()
        self._reported = threading.Event()

    # -- the interface of ui/dashboard.py's Dashboard ----------------------------------------------
    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid

    @property
    def alive(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def __getattr__(self, name: str) -> Any:
        if name in REPORTED:  # the child's, by the in-process Dashboard's names
            return getattr(self.report, name)
        raise AttributeError(name)

    @property
    def plots(self) -> SimpleNamespace:
        return SimpleNamespace(draws=self.report.draws)

    @property
    def controls(self) -> SimpleNamespace:
        """The child's Controls' counts (cancelled, handovers), asked for now."""
        self.refresh()
        return SimpleNamespace(cancelled=self.report.cancelled, handovers=self.report.handovers)

    def cpu_percent(self) -> float:
        """The child's update thread's CPU time in % of one core (as Dashboard.cpu_percent)."""
        r = self.report
        return 100.0 * r.cpu_s / r.wall_s if r.wall_s > 0 else 0.0

    # -- start, stop ------------------------------------------------------------------------------
    def start(self) -> None:
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        fd = theirs.fileno()
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "ui.dashboard_child", str(fd)],
                pass_fds=(fd,), stdin=subprocess.DEVNULL, stdout=2,
            )  # fmt: skip
        finally:
            theirs.close()
        self._conn = Connection(ours.detach())
        try:
            self._handshake()
        except BaseException:
            self._kill()
            raise
        self._thread = threading.Thread(target=self._bridge, name="dashboard-bridge",
                                        daemon=True)  # fmt: skip
        self._thread.start()

    def _handshake(self) -> None:
        conn = self._conn
        if conn is None:
            raise RuntimeError("start() opens the socket first")
        conn.send_bytes(_dumps(("start", self._settings, self.station.snapshot())))
        if not conn.poll(START_TIMEOUT_S):
            raise UserError(f"the dashboard's process did not start in {START_TIMEOUT_S:g} s")
        try:
            kind, value = pickle.loads(conn.recv_bytes())
        except (EOFError, OSError):
            code = None if self._proc is None else self._proc.wait(STOP_TIMEOUT_S)
            raise UserError(f"the dashboard's process exited at its start (code {code})") from None
        if kind == "error":
            raise UserError(value)
        self.port = int(value)

    def stop(self) -> None:
        """Stop the child and the bridge (idempotent); the child's last report is kept."""
        self._stopping = True
        self._stop.set()
        stuck = False
        if self._thread is not None:
            self._thread.join(2.0)
            stuck = self._thread.is_alive()  # a send blocked on a child that reads nothing
        conn = self._conn
        if conn is not None and self.alive and not stuck:
            with contextlib.suppress(OSError, EOFError):
                conn.send_bytes(_dumps(("stop",)))
                deadline = time.monotonic() + STOP_TIMEOUT_S
                while conn.poll(max(0.0, deadline - time.monotonic())):
                    self._handle(pickle.loads(conn.recv_bytes()))
        self._kill()

    def _kill(self) -> None:
        proc = self._proc
        if proc is not None:
            try:
                proc.wait(STOP_TIMEOUT_S if self._stopping else 0.0)
            except subprocess.TimeoutExpired:  # not gone when asked, or asked nothing (stuck)
                proc.kill()
                proc.wait(STOP_TIMEOUT_S)
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def refresh(self, timeout_s: float = REPORT_TIMEOUT_S) -> SimpleNamespace:
        """The child's figures, asked for now (the last ones if it does not answer in time)."""
        if self._thread is not None and self._thread.is_alive():
            self._reported.clear()
            self._want_report.set()
            self._reported.wait(timeout_s)
        return self.report

    # -- the bridge thread (the station's only dashboard work) ------------------------------------
    def _bridge(self) -> None:
        conn = self._conn
        if conn is None:
            return
        cpu0, wall0 = time.thread_time(), time.monotonic()
        period = 1.0 / self.update_hz
        last: StationSnapshot | None = None
        due = fast_until = 0.0
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                self.bridge_cpu_s = time.thread_time() - cpu0
                self.bridge_wall_s = now - wall0
                if conn.poll(max(0.0, due - now)):
                    if self._handle(pickle.loads(conn.recv_bytes())):
                        fast_until = time.monotonic() + FAST_FOR_S
                        due = 0.0
                    continue
                if self._want_report.is_set():
                    self._want_report.clear()
                    conn.send_bytes(_dumps(("report",)))
                snap = self.station.snapshot()
                if snap is not last:
                    t0, c0 = time.perf_counter(), time.thread_time()
                    conn.send_bytes(_dumps(("snapshot", *thin(snap, last, self.sends))))
                    self.send_cpu_s += time.thread_time() - c0
                    self.send_s += time.perf_counter() - t0
                    self.sends += 1
                    last = snap
                now = time.monotonic()
                due = now + (FAST_PERIOD_S if now < fast_until else period)
        except (EOFError, OSError):
            if not self._stop.is_set():
                self._died()
        except Exception as exc:  # a bad message: the dashboard is lost, the station flies on
            self._say(f"dashboard bridge failed: {type(exc).__name__}: {exc}")
            self._kill()
            self._died()

    def _handle(self, message: tuple) -> bool:
        """One message from the child; whether it was an operator's intent."""
        kind = message[0]
        if kind == "intent":
            self.station.submit(message[1])
            self.intents += 1
            if len(message) > 2:
                self.crossing_ms.append(1000.0 * (time.monotonic() - message[2]))
            return True
        if kind == "fly-again" and self.simulation is not None:
            self.simulation.fly_again(message[1])
            return True
        if kind == "report":
            self.report = _report_of(message[1])
            self._reported.set()
        return False

    def _died(self) -> None:
        proc = self._proc
        code = None
        if proc is not None:
            with contextlib.suppress(subprocess.TimeoutExpired):
                code = proc.wait(1.0)
        self.died = (
            f"dashboard process died (exit code {code}); the station flies on without it"
            " (Ctrl-C stops the station and leaves the vehicle safe)"
        )
        self._reported.set()
        self._say(self.died)
        note = getattr(self.station, "note", None)
        if note is not None:
            note(self.died, DEATHS)


# -- the child ------------------------------------------------------------------------------------
class RemoteStation:
    """The station as the child's Dashboard sees it: the newest snapshot received, intents sent
    back, and what the station's Dashboard would have read of it (`params`, `config.limits`,
    `config.wind_map`)."""

    def __init__(self, send: Callable[[tuple], None], settings: dict, first: StationSnapshot):
        self._send = send
        self._snapshot = first
        self._rows: deque[TickRow] = deque(first.recent_ticks, maxlen=RECENT_TICKS)
        self.params = settings["params"]
        self.config = SimpleNamespace(limits=settings["limits"], wind_map=settings["wind_map"])

    def submit(self, intent: Intent) -> None:
        self._send(("intent", intent, time.monotonic()))  # one clock for both processes

    def snapshot(self) -> StationSnapshot:
        return self._snapshot

    def receive(self, snapshot: StationSnapshot, all_rows: bool, with_trail: bool) -> None:
        """A snapshot as `thin` sent it, made whole again from the ones before: the rows kept
        (the station's last RECENT_TICKS), the last trail (and its count) received."""
        if all_rows:
            self._rows = deque(snapshot.recent_ticks, maxlen=RECENT_TICKS)
        else:
            self._rows.extend(snapshot.recent_ticks)
        previous = self._snapshot
        self._snapshot = replace(
            snapshot, recent_ticks=tuple(self._rows),
            trail_ned_m=snapshot.trail_ned_m if with_trail else previous.trail_ned_m,
            trail_count=snapshot.trail_count if with_trail else previous.trail_count,
        )  # fmt: skip


def _threads_cpu_s() -> dict[str, float]:
    """CPU s of each of this process's threads by name (Linux /proc; {} elsewhere)."""
    out: dict[str, float] = {}
    for thread in threading.enumerate():
        with contextlib.suppress(OSError, IndexError, ValueError):
            cpu_s = stat_cpu_s(f"/proc/self/task/{thread.native_id}/stat")
            out[thread.name] = out.get(thread.name, 0.0) + cpu_s
    return out


def _report(dashboard: Any) -> dict[str, Any]:
    """The child's figures (REPORT's keys)."""
    times = os.times()
    controls = dashboard.controls
    return {
        "cpu_s": dashboard.cpu_s, "wall_s": dashboard.wall_s, "updates": dashboard.updates,
        "draws": dashboard.plots.draws, "update_errors": dashboard.update_errors,
        "last_update_error": dashboard.last_update_error,
        "process_cpu_s": times.user + times.system, "threads_cpu_s": _threads_cpu_s(),
        "cancelled": 0 if controls is None else controls.cancelled,
        "handovers": [] if controls is None else list(controls.handovers),
    }  # fmt: skip


def child_main(fd: int) -> int:
    """The child (ui/dashboard_child.py, `python -m ui.dashboard_child FD`): serve the dashboard
    on the snapshots the socket FD brings."""
    ordinary_priority()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = os.getppid()
    conn = Connection(fd)
    lock = threading.Lock()

    def send(message: tuple) -> None:
        with lock, contextlib.suppress(OSError):
            conn.send_bytes(_dumps(message))

    try:
        kind, settings, first = pickle.loads(conn.recv_bytes())
    except (EOFError, OSError):
        return 1
    from ui.dashboard import Dashboard

    station = RemoteStation(send, settings, first)
    simulation = None
    if settings["simulation"] is not None:
        winds, wind = settings["simulation"]
        simulation = Simulation(winds, wind, lambda w: send(("fly-again", w)))
    options = {k: settings[k] for k in OPTIONS if k in settings}
    dashboard = Dashboard(station, **{**options, "simulation": simulation})
    try:
        dashboard.start()
    except UserError as exc:
        send(("error", str(exc)))
        return 2
    except Exception as exc:  # whatever stops viser serving, said to the station in words
        send(("error", f"the dashboard could not start: {type(exc).__name__}: {exc}"))
        return 1
    send(("ready", dashboard.port))
    try:
        while True:
            if not conn.poll(0.5):
                if os.getppid() != parent:  # the station is gone: never an orphan
                    break
                continue
            try:
                message = pickle.loads(conn.recv_bytes())
            except (EOFError, OSError):
                break
            if message[0] == "snapshot":
                station.receive(*message[1:])
            elif message[0] == "report":
                send(("report", _report(dashboard)))
            elif message[0] == "stop":
                break
    finally:
        dashboard.stop()
        send(("report", _report(dashboard)))
        conn.close()
    return 0
