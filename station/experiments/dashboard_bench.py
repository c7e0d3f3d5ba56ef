"""Does the control loop notice the dashboard? (`rgblimp bench-dashboard`)

The same flight (the emulated vehicle in real time, MHE-MPC, the same wind and seed, released
automatically once READY, flown for `duration_s` with no arena end so every flight is as long)
flown alternately without a dashboard and with the dashboard and `browsers` headless Chromium
pages connected to it (their plots drawn; `browsers` 0: the dashboard's server alone), in
`rounds` rounds of one run (the order alternates,
so a slow minute of a shared machine hits both). Per flight it takes the station loop's tick
lateness over the ticks from the release to the end, and with the dashboard the CPU time of
its update thread (its own clock: `Dashboard.cpu_percent`) and of viser's server threads
(/proc/self/task/<tid>/stat over the flight; in process mode the child's own report), in % of
one core.

The dashboard comes from the caller (`make_dashboards`: per mode, `make(runtime) -> started
dashboard`), because only the commands may import ui (tests/unit/test_layering.py). The modes
(MODES): "process", the dashboard in a process of its own fed by the station's snapshots
(ui/dashboard_process.py: the station keeps one bridge thread), and "in-process", the dashboard
in the station's process as before; with both, each round flies plain and both modes, so the
two are compared in one run.

Figures (`--json`: one object, the shape scripts rely on):
    plain, dashboard         per condition: ticks, late_p50_ms, late_p99_ms, late_max_ms,
                             overruns (pooled over its flights), flights
    late_p99_delta_ms        dashboard − plain p99 lateness (docs/experiments.md, Dashboard cost)
    dashboard_thread_cpu_percent   the update thread, mean over its flights
    viser_threads_cpu_percent      viser's server threads (websocket, serialisation)
    plot_draws_per_s         how often the plots were redrawn (15 Hz asked)
    update_hz                the dashboard's update rate (15 Hz asked)
    browsers_cpu_percent     the Chromium processes' CPU over the flight, % of one core
    browser_nice             the niceness the browsers ran at (`--browser-nice`: an operator's
                             browser on the station's own machine yielding to it)
    rt_priority              the SCHED_FIFO priority the station and the emulator ran at
                             (`--rt-priority`, station/runtime/priority.py), else null
    load_average             the machine's at the end (a shared machine's other load)
    browsers, rounds, duration_s, controller, wind
    dashboard_mode           the mode of the figures above ("process" or "in-process")
    dashboard_process_cpu_percent  the dashboard's process, all its threads (process mode;
                             else null): what the update thread and viser cost, off the station
    bridge_thread_cpu_percent      the station's bridge thread (process mode; else null): the
                             dashboard's whole cost in the station's process
    snapshot_send_us         the bridge thread's mean CPU time to pickle and send one snapshot,
                             µs (process mode; else null): the station's cost per update
    snapshot_send_wall_us    the same in wall time (waits for the GIL and a core included)
    modes                    per mode run, {mode: the keys from `dashboard` to
                             snapshot_send_wall_us above}; the top level's are the first mode's
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import replace
from typing import Any

import numpy as np

from station.common.cpu_time import stat_cpu_s
from station.common.errors import UserError
from station.common.percentiles import summary
from station.flight.safety import SafetyLimits
from station.params.arena import load_arena
from station.params.vehicle import load_vehicle
from station.runtime.loop import StationConfig, StationRuntime
from station.runtime.priority import ordinary_priority
from station.simulation.emulated_vehicle import EmulatedVehicle

CHROMIUM_ARGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]  # fmt: skip
TICK_S = os.sysconf("SC_CLK_TCK")


def _thread_cpu_s(native_id: int) -> float:
    try:
        return stat_cpu_s(f"/proc/self/task/{native_id}/stat")
    except OSError:
        return 0.0


def _stat(pid: str) -> tuple[str, int, float] | None:
    """(command name, parent pid, CPU s) of a process from /proc, None when it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            text = f.read()
    except OSError:
        return None
    name = text[text.index("(") + 1 : text.rindex(")")]
    fields = text.rsplit(")", 1)[1].split()
    return name, int(fields[1]), (int(fields[11]) + int(fields[12])) / TICK_S


def browser_processes() -> dict[int, float]:
    """This process's Chromium descendants and the CPU s each has used."""
    table = {int(p): st for p in os.listdir("/proc") if p.isdigit() and (st := _stat(p))}
    mine, found = {os.getpid()}, True
    while found:
        found = False
        for pid, (_, ppid, _) in table.items():
            if ppid in mine and pid not in mine:
                mine.add(pid)
                found = True
    return {pid: table[pid][2] for pid in mine if "chrom" in table[pid][0]}


def _viser_threads() -> list[int]:
    """Native ids of the threads the dashboard's server runs (not the station's, not ours)."""
    mine = {"station-loop", "station-build", "dashboard-update", "MainThread", "bench-watch",
            "dashboard-bridge"}  # fmt: skip
    return [
        t.native_id
        for t in threading.enumerate()
        if t.native_id is not None and t.name not in mine and not t.name.startswith("udp")
    ]


def _flight(
    seed: int, wind: str, controller: str, duration_s: float, browsers: int, nice: int,
    make_dashboard: Callable[[StationRuntime], Any] | None, rt_priority: int | None = None,
) -> dict[str, Any]:  # fmt: skip
    arena = load_arena("paper")
    limits = SafetyLimits(
        lateral_limit_m=arena.limits.lateral_limit_m, arena_length_m=math.inf,
        altitude_min_m=arena.limits.below_floor_m, altitude_max_m=arena.limits.ceiling_m,
        floor_m=arena.limits.landed_m,
    )  # fmt: skip
    with EmulatedVehicle(wind=wind, seed=seed, rt_priority=rt_priority) as vehicle:
        runtime = StationRuntime(
            StationConfig(
                device_uri=vehicle.device_uri, mocap_uri=vehicle.mocap_uri, key=vehicle.key,
                truth_uri=vehicle.truth_uri, controller=controller, max_flight_s=duration_s,
                limits=limits, rt_priority=rt_priority,
            ),
            load_vehicle("rgblimp-q"),
        )  # fmt: skip
        runtime.start()
        dashboard = None
        pages = None
        try:
            if make_dashboard is not None:
                dashboard = make_dashboard(runtime)
                pages = _open_pages(dashboard.url, browsers)
                for pid in browser_processes() if nice else ():
                    os.setpriority(os.PRIO_PROCESS, pid, nice)
            _wait(lambda: runtime.snapshot().state == "READY", 30, runtime, "READY")
            runtime.config = replace(runtime.config, auto_fly=True)  # now the pages are up
            _wait(lambda: runtime.snapshot().state == "FLYING", 30, runtime, "FLYING")
            first = len(runtime.jitter_ms)
            draws0 = updates0 = 0
            cpu0 = wall0 = 0.0
            threads: list[int] = []
            if dashboard is not None:
                _refresh(dashboard)
                draws0, updates0 = dashboard.plots.draws, dashboard.updates
                cpu0, wall0 = dashboard.cpu_s, dashboard.wall_s
                threads = _viser_threads()
                child0 = _child_figures(dashboard)
            viser0, t0 = sum(_thread_cpu_s(n) for n in threads), time.monotonic()
            chromium0 = browser_processes()
            _wait(runtime.finished.is_set, duration_s + 30, runtime, "the flight's end")
            late = list(runtime.jitter_ms)[first:]
            elapsed = time.monotonic() - t0
            out: dict[str, Any] = {"late_ms": late, "overruns": runtime.tick_stats()["overruns"]}
            if dashboard is not None:
                _refresh(dashboard)
                out["dashboard_cpu_percent"] = (
                    100 * (dashboard.cpu_s - cpu0) / max(1e-9, dashboard.wall_s - wall0)
                )
                viser = sum(_thread_cpu_s(n) for n in threads) - viser0
                child = _child_figures(dashboard)
                if child is not None and child0 is not None:  # viser runs in the child
                    viser = child["viser_s"] - child0["viser_s"]
                    out["process_cpu_percent"] = 100 * (child["cpu_s"] - child0["cpu_s"]) / elapsed
                    out["bridge_cpu_percent"] = (
                        100 * (child["bridge_s"] - child0["bridge_s"]) / elapsed
                    )
                    sends = max(1, child["sends"] - child0["sends"])
                    out["send_us"] = 1e6 * (child["send_cpu_s"] - child0["send_cpu_s"]) / sends
                    out["send_wall_us"] = 1e6 * (child["send_s"] - child0["send_s"]) / sends
                out["viser_cpu_percent"] = 100 * viser / elapsed
                out["plot_draws_per_s"] = (dashboard.plots.draws - draws0) / elapsed
                out["update_hz"] = (dashboard.updates - updates0) / elapsed
                used = browser_processes()
                spent = sum(cpu - chromium0.get(pid, 0.0) for pid, cpu in used.items())
                out["browsers_cpu_percent"] = 100 * spent / elapsed
            return out
        finally:
            if pages is not None:
                with contextlib.suppress(OSError):
                    pages.communicate("", timeout=30)
            if dashboard is not None:
                dashboard.stop()
            runtime.stop()


def _refresh(dashboard: Any) -> None:
    """A dashboard in its own process reports its figures when asked (ui/dashboard_process.py)."""
    refresh = getattr(dashboard, "refresh", None)
    if refresh is not None:
        refresh()


def _child_figures(dashboard: Any) -> dict[str, float] | None:
    """A dashboard process's own figures, cumulative: the child's CPU s, its viser threads' CPU s
    (all but its main thread, which reads the socket, and the update thread), and the station's
    side, the bridge thread's CPU s, its snapshots sent and the time pickling and sending them;
    None for a dashboard in the station's process."""
    report = getattr(dashboard, "report", None)
    if report is None:
        return None
    viser = sum(
        cpu for name, cpu in report.threads_cpu_s.items()
        if name not in ("MainThread", "dashboard-update")
    )  # fmt: skip
    return {
        "cpu_s": report.process_cpu_s, "viser_s": viser, "bridge_s": dashboard.bridge_cpu_s,
        "sends": dashboard.sends, "send_s": dashboard.send_s, "send_cpu_s": dashboard.send_cpu_s,
    }  # fmt: skip


def _open_pages(url: str, browsers: int) -> subprocess.Popen | None:
    """`browsers` Chromium instances with the dashboard loaded and its plots drawn, driven by a
    child process (`python -m station.experiments.dashboard_bench URL N`), as an operator's
    browsers are other processes: no playwright in the station's process."""
    if browsers == 0:
        return None
    child = subprocess.Popen(
        [sys.executable, "-m", "station.experiments.dashboard_bench", url, str(browsers)],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    line = child.stdout.readline() if child.stdout else ""
    if line.strip() != "ready":
        child.kill()
        raise UserError(
            f"bench-dashboard: the browsers did not start ({line.strip() or 'no word'})"
        )
    return child


def _pages_main(url: str, browsers: int) -> None:
    """The child's part: open the pages, say "ready", keep them open until stdin ends. The
    browsers are ordinary programs even when the station that started this is real-time."""
    ordinary_priority()
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        print("playwright missing: pip install '.[test]'", flush=True)
        return
    chromium = shutil.which("chromium") or "/usr/bin/chromium"
    if not os.path.exists(chromium):
        print("chromium missing: apt-get install -y chromium", flush=True)
        return
    with sync_playwright() as pw:
        opened = []
        for _ in range(browsers):
            browser = pw.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS)
            opened.append(browser)
            page = browser.new_page(viewport={"width": 1280, "height": 760})
            page.set_default_timeout(90_000)
            page.goto(url)
            page.locator(".uplot canvas").nth(7).wait_for()
        print("ready", flush=True)
        sys.stdin.read()
        for browser in opened:
            browser.close()


def _wait(done: Callable[[], bool], timeout_s: float, runtime: StationRuntime, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not done():
        if time.monotonic() > deadline:
            snap = runtime.snapshot()
            why = "; ".join(snap.readiness_reasons)
            raise UserError(
                f"bench-dashboard: no {what} within {timeout_s:g} s (state {snap.state}: {why})"
            )
        time.sleep(0.05)


def _pooled(flights: list[dict[str, Any]]) -> dict[str, Any]:
    late = [v for f in flights for v in f["late_ms"]]
    s = summary(late, (0.5, 0.99))
    return {
        "flights": len(flights),
        "ticks": s["n"],
        "late_p50_ms": round(s["p50"], 3),
        "late_p99_ms": round(s["p99"], 3),
        "late_max_ms": round(s["max"], 3),
        "overruns": int(sum(f["overruns"] for f in flights)),
    }


MODES = ("process", "in-process")
"""The dashboard in its own process (ui/dashboard_process.py, what `rgblimp fly` and `station`
run), or in the station's (ui/dashboard.py's Dashboard, as before: the comparison)."""


def dashboard_bench(
    make_dashboards: Mapping[str, Callable[[StationRuntime], Any]],
    *,
    rounds: int = 2,
    duration_s: float = 20.0,
    browsers: int = 2,
    wind: str = "crosswind-1.0",
    controller: str = "mhe-mpc",
    seed: int = 0,
    browser_nice: int = 0,
    rt_priority: int | None = None,
) -> dict[str, Any]:
    """The figures of the module docstring, for each dashboard mode of `make_dashboards` (its
    order: the first mode's figures are the top level's). `rt_priority`: this process (the
    station, and an in-process dashboard) goes real-time at the first flight's start, for
    good."""
    modes = list(make_dashboards)
    plain: list[dict[str, Any]] = []
    shown: dict[str, list[dict[str, Any]]] = {mode: [] for mode in modes}
    for r in range(rounds):
        conditions: list[str | None] = [None, *modes]
        order = conditions if r % 2 == 0 else conditions[::-1]
        for mode in order:
            f = _flight(seed, wind, controller, duration_s, browsers, browser_nice,
                        None if mode is None else make_dashboards[mode], rt_priority)  # fmt: skip
            (plain if mode is None else shown[mode]).append(f)
    a = _pooled(plain)
    figures = {mode: _mode_figures(a, shown[mode], mode) for mode in modes}
    return {
        "plain": a,
        **figures[modes[0]],
        "modes": figures,
        "load_average": [round(v, 2) for v in os.getloadavg()],
        "browsers": browsers,
        "browser_nice": browser_nice,
        "rt_priority": rt_priority,
        "rounds": rounds,
        "duration_s": duration_s,
        "controller": controller,
        "wind": wind,
    }


def _mode_figures(plain: dict[str, Any], shown: list[dict[str, Any]], mode: str) -> dict:
    b = _pooled(shown)

    def mean(key: str) -> float | None:
        values = [f[key] for f in shown if key in f]
        return round(float(np.mean(values)), 2) if values else None

    return {
        "dashboard": b,
        "late_p99_delta_ms": round(b["late_p99_ms"] - plain["late_p99_ms"], 3),
        "dashboard_thread_cpu_percent": mean("dashboard_cpu_percent"),
        "viser_threads_cpu_percent": mean("viser_cpu_percent"),
        "plot_draws_per_s": mean("plot_draws_per_s"),
        "update_hz": mean("update_hz"),
        "browsers_cpu_percent": mean("browsers_cpu_percent"),
        "dashboard_mode": mode,
        "dashboard_process_cpu_percent": mean("process_cpu_percent"),
        "bridge_thread_cpu_percent": mean("bridge_cpu_percent"),
        "snapshot_send_us": mean("send_us"),
        "snapshot_send_wall_us": mean("send_wall_us"),
    }


if __name__ == "__main__":
    _pages_main(sys.argv[1], int(sys.argv[2]))
