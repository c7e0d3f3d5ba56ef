"""How fast an operator's Abort takes effect: click → device Ack, click → ABORTED in the page.

The real parts: the emulated vehicle (`rgblimp device-emulator --realtime`, a child process,
mocap flowing), the real-time station over UDP on 127.0.0.1, the dashboard (given by the caller:
experiments may not import ui) and Debian's headless Chromium driven by Playwright. Each trial,
with the station READY:

1. the page clicks the Abort button from JavaScript (`element.click()`, so Playwright's own
   actionability waits are not timed) and notes the wall clock (`performance.timeOrigin +
   performance.now()`, ms);
2. "device Ack": this process polls the station's snapshot every millisecond and notes the wall
   clock when "Abort acknowledged" appears in it: the device's Ack received and published by
   the station (so the figure includes the station's 25 ms tick, on both the Abort's way out and
   the Ack's way in, never less than the operator would see);
3. "drawn": a MutationObserver in the page notes the wall clock when the controls' heading
   reads ABORTED (ui/controls.py), i.e. the state was drawn in the DOM;
4. Reset abort, wait for READY again, in the station and drawn in the page.

Then as many aborts submitted to the station directly (`runtime.submit`), timed to the Ack the
same way: the station's and the device's share, without the browser and viser. With the
dashboard in its own process (ui/dashboard_process.py), `intent_crossing_ms` is each clicked
Abort's way from that process's `submit` to the station's (null in process).

Both clocks are this machine's wall clock (the browser's and Python's), read to the millisecond.
What it costs: a 3D scene rendered in software by the headless browser on the same cores.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import time
from collections.abc import Callable, Iterator
from typing import Any

from station.common.errors import UserError
from station.common.percentiles import summary
from station.params.vehicle import load_vehicle
from station.runtime.flight_state import Intent, IntentKind
from station.runtime.loop import StationConfig, StationRuntime
from station.simulation.emulated_vehicle import EmulatedVehicle

CHROMIUM_ARGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]  # fmt: skip
ABORT_BUTTON = "ABORT (Esc)"
WATCH_JS = """() => {
  window.__abortedAt = null;
  if (window.__observer) return;
  const look = () => {
    if (window.__abortedAt !== null) return;
    for (const h of document.querySelectorAll('h3')) {
      if (h.textContent.trim() === 'ABORTED') {
        window.__abortedAt = performance.timeOrigin + performance.now();
        return;
      }
    }
  };
  window.__observer = new MutationObserver(look);
  window.__observer.observe(document.body, {subtree: true, childList: true, characterData: true});
}"""
READY_JS = """() => [...document.querySelectorAll('h3')]
  .some((h) => h.textContent.trim() === 'READY')"""
CLICK_JS = """(label) => {
  window.__abortedAt = null;
  const button = [...document.querySelectorAll('button')]
    .find((b) => b.textContent.trim() === label);
  const t = performance.timeOrigin + performance.now();
  button.click();
  return t;
}"""


def _wait(runtime: StationRuntime, done: Callable[[Any], bool], timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        snap = runtime.snapshot()
        if done(snap):
            return snap
        time.sleep(0.001)
    raise UserError(
        f"bench-abort: no {what} within {timeout_s:g} s (state {snap.state}; {snap.events})"
    )


def _last_ack(snap: Any) -> str:
    """The newest "Abort acknowledged" event (its text carries its time), "" when none."""
    return next((e for e in reversed(snap.events) if e.endswith("Abort acknowledged")), "")


def _acked_after(before: str) -> Callable[[Any], bool]:
    return lambda snap: _last_ack(snap) not in ("", before)


@contextlib.contextmanager
def _station(transport: str, rt_priority: int | None) -> Iterator[StationRuntime]:
    with EmulatedVehicle(transport=transport, rt_priority=rt_priority) as vehicle:
        runtime = StationRuntime(
            StationConfig(device_uri=vehicle.device_uri, mocap_uri=vehicle.mocap_uri,
                          key=vehicle.key, truth_uri=vehicle.truth_uri, controller="pid",
                          rt_priority=rt_priority),
            load_vehicle("rgblimp-q"),
        )  # fmt: skip
        runtime.start()
        try:
            yield runtime
        finally:
            runtime.stop()


def _clicked(
    runtime: StationRuntime, make_dashboard: Callable[[StationRuntime], Any], browser: Any,
    trials: int, ack_ms: list[float], drawn_ms: list[float], crossing_ms: list[float],
) -> dict[str, float]:  # fmt: skip
    """Abort clicked in the page `trials` times: click → Ack and → drawn appended, and for a
    dashboard in its own process each Abort's crossing to the station; the station's tick
    statistics meanwhile."""
    dashboard = make_dashboard(runtime)
    try:
        _wait(runtime, lambda s: s.state == "READY", 30, "READY")
        page = browser.new_page(viewport={"width": 800, "height": 600})
        page.set_default_timeout(60_000)
        page.goto(dashboard.url)
        page.get_by_text("you hold control").wait_for()
        page.evaluate(WATCH_JS)
        for _ in range(trials):
            _wait(runtime, lambda s: s.state == "READY", 30, "READY")
            page.wait_for_function(READY_JS)  # the last trial's ABORTED is gone
            before = _last_ack(runtime.snapshot())
            clicked = page.evaluate(CLICK_JS, ABORT_BUTTON) / 1000
            _wait(runtime, _acked_after(before), 5, "Abort Ack")
            ack_ms.append((time.time() - clicked) * 1000)
            page.wait_for_function("() => window.__abortedAt !== null")
            drawn_ms.append(page.evaluate("() => window.__abortedAt") - clicked * 1000)
            runtime.submit(Intent(IntentKind.RESET_ABORT))
            _wait(runtime, lambda s: s.state != "ABORTED", 10, "reset")
        ticks = runtime.tick_stats()
        page.close()
        crossing_ms += getattr(dashboard, "crossing_ms", [])
        return ticks
    finally:
        dashboard.stop()


def _submitted(runtime: StationRuntime, trials: int, submit_ms: list[float]) -> None:
    """The same path without the browser and viser (the station's part): submit → Ack."""
    for _ in range(trials):
        _wait(runtime, lambda s: s.state == "READY", 30, "READY")
        before = _last_ack(runtime.snapshot())
        submitted = time.time()
        runtime.submit(Intent(IntentKind.ABORT))
        _wait(runtime, _acked_after(before), 5, "Abort Ack")
        submit_ms.append((time.time() - submitted) * 1000)
        runtime.submit(Intent(IntentKind.RESET_ABORT))
        _wait(runtime, lambda s: s.state != "ABORTED", 10, "reset")


def abort_bench(
    make_dashboard: Callable[[StationRuntime], Any],
    trials: int = 50,
    transport: str = "udp",
    chromium: str | None = None,
    rt_priority: int | None = None,
) -> dict[str, Any]:
    """Click → Ack and click → drawn percentiles (ms) over `trials` aborts; see the module
    docstring. `make_dashboard(runtime)` returns a started dashboard (with `.url`, `.stop()`)."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        raise UserError("bench-abort needs playwright: pip install '.[test]'") from None
    exe = chromium or shutil.which("chromium") or "/usr/bin/chromium"
    if not os.path.exists(exe):
        raise UserError(f"bench-abort needs Chromium ({exe} missing): apt-get install chromium")
    ack_ms: list[float] = []
    drawn_ms: list[float] = []
    submit_ms: list[float] = []
    crossing_ms: list[float] = []
    load_before = os.getloadavg()
    # The browser starts first: an ordinary process even when the station goes real-time.
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
        try:
            with _station(transport, rt_priority) as runtime:
                ticks = _clicked(runtime, make_dashboard, browser, trials, ack_ms, drawn_ms,
                                 crossing_ms)  # fmt: skip
                _submitted(runtime, trials, submit_ms)
        finally:
            browser.close()
    ack, drawn = summary(ack_ms, (0.5, 0.99)), summary(drawn_ms, (0.5, 0.99))
    return {
        "trials": trials,
        "transport": transport,
        "click_to_ack_ms": {k: round(v, 1) for k, v in ack.items() if k != "n"},
        "click_to_drawn_ms": {k: round(v, 1) for k, v in drawn.items() if k != "n"},
        "submit_to_ack_ms": {
            k: round(v, 1) for k, v in summary(submit_ms, (0.5, 0.99)).items() if k != "n"
        },
        "intent_crossing_ms": {
            k: round(v, 3) for k, v in summary(crossing_ms, (0.5, 0.99)).items() if k != "n"
        }
        if crossing_ms
        else None,  # fmt: skip
        "targets_ms": {"click_to_ack_p99": 100.0, "click_to_drawn_p99": 250.0},
        "met": ack["p99"] < 100.0 and drawn["p99"] < 250.0,
        # How late the station's own 40 Hz tick ran meanwhile: a loaded machine shows here first.
        "station_tick_late_ms": {
            k: round(ticks.get(f"late_{k}_ms", math.nan), 1) for k in ("p50", "p99", "max")
        },  # fmt: skip
        "rt_priority": rt_priority,
        "load_average_before": [round(v, 2) for v in load_before],
        "load_average_after": [round(v, 2) for v in os.getloadavg()],
    }
