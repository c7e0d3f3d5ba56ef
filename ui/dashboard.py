"""The live dashboard: a viser server showing the station's snapshot and sending operator intents.

    dashboard = Dashboard(runtime, port=8080, controllers=OPERATOR_CHOICES, wind="calm")
    dashboard.start()   # binds 127.0.0.1 unless a host is given deliberately
    print(dashboard.url)
    ...
    dashboard.stop()

Threads: viser runs its own server thread; button and dropdown callbacks run on it and only
enqueue an `Intent` with `station.submit` (never any work). The operator's controls, one browser
in control at a time, are ui/controls.py's. The "dashboard-update" thread reads
`station.runtime.snapshot()` at `update_hz` and moves the scene (ui/scene.py) and the GUI texts; it
sends a text only when it changed, so an idle dashboard costs little.
"""

from __future__ import annotations

import contextlib
import sys
import threading
import time
from collections.abc import Sequence
from typing import Protocol

import viser

from firmware_protocol.state import P_NED
from station.common.errors import UserError
from station.params.arena import Arena, paper_arena
from station.runtime.flight_state import Intent
from station.runtime.snapshot import StationSnapshot
from ui.controls import Controls, Simulation
from ui.scene import ArenaScene

FAST_PERIOD_S = 0.005
FAST_FOR_S = 0.3
"""After an intent, how often and how long the update thread redraws the controls (a tick is
25 ms; the device's answer comes within a few ticks); the rest keeps `update_hz`."""


class Station(Protocol):
    def submit(self, intent: Intent) -> None: ...

    def snapshot(self) -> StationSnapshot: ...


def status_markdown(s: StationSnapshot) -> str:
    lines = [f"## State: {s.state}"]
    if s.abort_reason:
        lines.append(f"**Abort latched:** {s.abort_reason}")
    if s.end_reason:
        lines.append(f"**Flight ended:** {s.end_reason}")
    if s.readiness_reasons:
        lines.append("**Not ready:**")
        lines += [f"- {r}" for r in s.readiness_reasons]
    else:
        lines.append("Readiness: every check passes (rates, pose on the releaser, battery)")
    if s.notice:
        lines.append(f"**Last notice:** {s.notice}")
    lines.append(f"Device {s.device_id} boot {s.boot_id}: {s.device_state or '?'}"
                 f" (watchdog {s.watchdog or '?'})")  # fmt: skip
    return "\n\n".join(lines)


def _fmt(values: Sequence[float] | None, unit: str, digits: int = 2) -> str:
    if values is None:
        return "–"
    return ", ".join(f"{v:.{digits}f}" for v in values) + f" {unit}"


def telemetry_markdown(s: StationSnapshot) -> str:
    link = s.link or {}
    rates = ", ".join(f"{k} {v:.0f} Hz" for k, v in s.rates_hz.items())
    c = s.counters or {}
    pose = None if s.pose_ned is None else s.pose_ned[P_NED]
    rtt = link.get("rtt_last_ms")
    solver = "; ".join(
        f"{name} {v['status'][:48]} ({v['solve_time_ms']:.1f} ms)" for name, v in s.solver.items()
    )
    rows = [
        f"Controller **{s.controller}**; {solver or 'no solve yet'}",
        f"Pose NED {_fmt(pose, 'm')}",
        f"Wind estimate {_fmt(s.wind_hat_ned_mps, 'm/s')};"
        f" truth {_fmt(s.wind_true_ned_mps, 'm/s')}",
        f"Command {_fmt(s.command, '(gf, mm, mm)', 1)}; applied {_fmt(s.applied, '', 1)}",
        f"Rates: {rates}",
        f"Link: sent {link.get('frames_sent', 0)}, received {link.get('frames_received', 0)},"
        f" lost {link.get('lost', 0)}, RTT {'–' if rtt is None else f'{rtt:.1f} ms'}",
        f"Rejected {c.get('rejected', {})}; Nacks {c.get('nacks', {})};"
        f" vetoes {c.get('vetoes', {})}; solver failures"
        f" {c.get('estimator failures', 0) + c.get('controller failures', 0)};"
        f" tick overruns {c.get('tick overruns', 0)}",
    ]
    return "\n\n".join(rows)


class Dashboard:
    """See the module docstring."""

    def __init__(
        self,
        station: Station,
        *,
        host: str = "127.0.0.1",
        port: int = 8080,
        controllers: Sequence[str] = (),
        wind: str | None = None,
        arena: Arena | None = None,
        update_hz: float = 15.0,
        simulation: Simulation | None = None,
    ) -> None:
        self.station = station
        self.arena = arena or paper_arena()
        self.host, self.port = host, port
        self.controllers = tuple(controllers)
        self.wind = wind
        self.update_hz = update_hz
        self.simulation = simulation
        self.server: viser.ViserServer | None = None
        self._stop = threading.Event()
        self._wake = threading.Event()
        """Set when an operator's intent was submitted: the update thread then redraws every
        FAST_PERIOD_S for FAST_FOR_S, so the state it causes (ABORTED) is drawn within a few ms
        of the station's tick, not up to a whole update period later."""
        self._thread: threading.Thread | None = None
        self.update_errors = 0
        self.last_update_error = ""

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    def start(self) -> None:
        # viser prints a banner on stdout; keep stdout for the commands' own output (--json).
        with contextlib.redirect_stdout(sys.stderr):
            server = viser.ViserServer(host=self.host, port=self.port, verbose=False)
        if self.port and server.get_port() != self.port:
            server.stop()
            raise UserError(f"--dashboard-port {self.port}: the port is in use; choose another")
        self.server = server
        self.port = server.get_port()
        self._build_gui(server)
        self.scene = ArenaScene(server, self.wind, self.arena)
        self._thread = threading.Thread(target=self._update_loop, name="dashboard-update",
                                        daemon=True)  # fmt: skip
        self._thread.start()

    def _build_gui(self, server: viser.ViserServer) -> None:
        gui = server.gui
        self.status = gui.add_markdown("## State: –", order=0)
        self.controls = Controls(
            server, self.station, controllers=self.controllers, simulation=self.simulation,
            on_intent=self._wake.set,
        )  # fmt: skip
        self.details = gui.add_markdown("", order=100)

    def _update_loop(self) -> None:
        shown: dict[int, str] = {}
        period = 1.0 / self.update_hz
        fast_until = next_full = 0.0
        while True:
            now = time.monotonic()
            if self._wake.wait(FAST_PERIOD_S if now < fast_until else period):
                self._wake.clear()
                fast_until = time.monotonic() + FAST_FOR_S
            if self._stop.is_set():
                break
            snap = self.station.snapshot()
            full = time.monotonic() >= next_full
            try:
                if full:  # the fast redraws are the controls' only (their own cache)
                    next_full = time.monotonic() + period
                    for handle, text in ((self.status, status_markdown(snap)),
                                         (self.details, telemetry_markdown(snap))):  # fmt: skip
                        if shown.get(id(handle)) != text:
                            handle.content = text
                            shown[id(handle)] = text
                    self.scene.update(snap)
                self.controls.update(snap)
            except Exception as exc:  # a display problem must not end the updates; count it
                self.update_errors += 1
                self.last_update_error = repr(exc)

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(2.0)
        if self.server is not None:
            with contextlib.redirect_stdout(sys.stderr):
                self.server.stop()
            self.server = None
