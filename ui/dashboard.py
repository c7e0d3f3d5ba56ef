"""The live dashboard: a viser server showing the station's snapshot and sending operator intents.

    dashboard = Dashboard(runtime, port=8080, controllers=OPERATOR_CHOICES, wind="calm")
    dashboard.start()   # binds 127.0.0.1 unless a host is given deliberately
    print(dashboard.url)
    ...
    dashboard.stop()

Threads: viser runs its own server thread; button and dropdown callbacks run on it and only
enqueue an `Intent` with `station.submit` (never any work). The operator's controls, one browser
in control at a time, are ui/controls.py's. The "dashboard-update" thread reads
`station.runtime.snapshot()` at `update_hz` and moves the scene (ui/scene.py), the instruments
(ui/instruments.py), the time plots (ui/plots.py, redrawn at `plot_hz`) and the GUI texts; it
sends a text only when it changed, so an idle dashboard costs little. Its CPU time is counted
(`cpu_percent`) for `rgblimp bench-dashboard` (docs/experiments.md, Dashboard cost).

Given a `replay` (`rgblimp replay`: station/runtime/replay.py's LogReplay, which is then also
the `station`), the same views show a flight log: ui/replay.py's play, pause, time slider and
speed take the operator's controls' place, which are not built (nothing is commanded), and the
status says that readiness is not in the log.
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
from station.flight.safety import SafetyLimits
from station.params.arena import Arena, paper_arena
from station.runtime.flight_state import Intent
from station.runtime.snapshot import StationSnapshot
from ui.controls import Controls, Simulation
from ui.instruments import Instruments
from ui.plots import TimePlots
from ui.replay import Replay, ReplayPanel
from ui.scene import LEGEND, ArenaScene, fans_markdown

FAST_PERIOD_S = 0.005
FAST_FOR_S = 0.3
"""After an intent, how often and how long the update thread redraws the controls (a tick is
25 ms; the device's answer comes within a few ticks); the rest keeps `update_hz`."""
DETAILS_EVERY = 5
"""The figures text changes every update and the page compiles each markdown it gets (MDX): it
is sent every this many full updates (3 Hz)."""


class Station(Protocol):
    def submit(self, intent: Intent) -> None: ...

    def snapshot(self) -> StationSnapshot: ...


def status_markdown(s: StationSnapshot, replay: bool = False) -> str:
    lines = [f"## State: {s.state}" + (" (replay)" if replay else "")]
    if s.abort_reason:
        lines.append(f"**Abort latched:** {s.abort_reason}")
    if s.end_reason:
        lines.append(f"**Flight ended:** {s.end_reason}")
    if s.readiness_reasons:
        lines.append("**Not ready:**")
        lines += [f"- {r}" for r in s.readiness_reasons]
    elif not replay:
        lines.append("Readiness: every check passes (rates, pose on the releaser, battery)")
    if s.notice:
        lines.append(f"**Last notice:** {s.notice}")
    return "\n\n".join(lines)


def _fmt(values: Sequence[float] | None, unit: str, digits: int = 2) -> str:
    if values is None:
        return "–"
    return ", ".join(f"{v:.{digits}f}" for v in values) + f" {unit}"


def telemetry_markdown(s: StationSnapshot) -> str:
    rates = ", ".join(f"{k} {v:.0f} Hz" for k, v in s.rates_hz.items())
    c = s.counters or {}
    pose = None if s.pose_ned is None else s.pose_ned[P_NED]
    solver = "; ".join(
        f"{name} {v['status'][:48]} ({v['solve_time_ms']:.1f} ms)" for name, v in s.solver.items()
    )
    rows = [
        f"Controller **{s.controller}**; {solver or 'no solve yet'}",
        f"Pose NED {_fmt(pose, 'm')}",
        f"Wind estimate {_fmt(s.wind_hat_ned_mps, 'm/s')};"
        f" truth {_fmt(s.wind_true_ned_mps, 'm/s')}",
        f"Rates: {rates}",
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
        plot_hz: float = 15.0,
        replay: Replay | None = None,
    ) -> None:
        self.station = station
        self.arena = arena or paper_arena()
        self.host, self.port = host, port
        self.controllers = tuple(controllers)
        self.wind = wind
        self.update_hz = update_hz
        self.plot_hz = plot_hz
        self.cpu_s = 0.0
        """CPU time the update thread has used (its own work and the messages it queues)."""
        self.wall_s = 0.0
        self.updates = 0
        """Full updates made (the texts, instruments, plots and scene)."""
        self.simulation = simulation
        self.replay = replay
        self.controls: Controls | None = None
        self.replay_panel: ReplayPanel | None = None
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
        self._build_views(server)
        self._thread = threading.Thread(target=self._update_loop, name="dashboard-update",
                                        daemon=True)  # fmt: skip
        self._thread.start()

    def _build_gui(self, server: viser.ViserServer) -> None:
        gui = server.gui
        self.status = gui.add_markdown("## State: –", order=0)
        if self.replay is not None:
            self.replay_panel = ReplayPanel(server, self.replay, on_change=self._wake.set)
        else:
            self.controls = Controls(
                server, self.station, controllers=self.controllers,
                simulation=self.simulation, on_intent=self._wake.set,
            )  # fmt: skip
        self.details = gui.add_markdown("", order=100)

    def _build_views(self, server: viser.ViserServer) -> None:
        """The instruments, the time plots and the 3D scene with its legend (after the
        controls), for the station's vehicle and limits where it has them."""
        params = getattr(self.station, "params", None)
        limits = getattr(getattr(self.station, "config", None), "limits", None)
        server.gui.configure_theme(control_width="large")  # room for the plots and panels
        battery = getattr(params, "battery", None)
        self.instruments = Instruments(
            server, limits if isinstance(limits, SafetyLimits) else None, order=110,
            battery_min_v=getattr(battery, "min_ready_v", None),
        )  # fmt: skip
        self.plots = TimePlots(server, self.arena, plot_hz=self.plot_hz, order=200)
        server.gui.add_markdown(LEGEND, order=300)
        wind_map = getattr(getattr(self.station, "config", None), "wind_map", None)
        self.scene = ArenaScene(server, self.wind, self.arena, params, wind_map)
        self.fans_text = server.gui.add_markdown(fans_markdown(self.scene.fans), order=301)

    def cpu_percent(self) -> float:
        """The update thread's CPU time in % of one core since it started."""
        return 100.0 * self.cpu_s / self.wall_s if self.wall_s > 0 else 0.0

    def _update_loop(self) -> None:
        shown: dict[int, str] = {}
        period = 1.0 / self.update_hz
        fast_until = next_full = 0.0
        cpu0, wall0 = time.thread_time(), time.monotonic()
        while True:
            self.cpu_s, self.wall_s = time.thread_time() - cpu0, time.monotonic() - wall0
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
                    texts = [(self.status, status_markdown(snap, self.replay is not None))]
                    if self.updates % DETAILS_EVERY == 0:
                        texts.append((self.details, telemetry_markdown(snap)))
                    self.updates += 1
                    for handle, text in texts:
                        if shown.get(id(handle)) != text:
                            handle.content = text
                            shown[id(handle)] = text
                    self.instruments.update(snap)
                    self.plots.update(snap, time.monotonic())
                    self.scene.update(snap)
                    fans = fans_markdown(self.scene.fans)
                    if shown.get(id(self.fans_text)) != fans:
                        self.fans_text.content = shown[id(self.fans_text)] = fans
                    if self.replay_panel is not None:
                        self.replay_panel.update(snap)
                if self.controls is not None:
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
