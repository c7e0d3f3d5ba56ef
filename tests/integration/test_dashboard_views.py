"""The dashboard's plots, 3D scene and instruments in Debian's headless Chromium during a flight.

A real station flies the emulator (MHE-MPC, a crosswind, no arena end) with the dashboard; the
page is a real viser page over its websocket. What the page draws is judged from the page
itself: the uPlot canvases' pixels change while the vehicle flies; the MPC plan's magenta and
the vehicle's yellow moving mass appear in the 3D view's pixels (nothing else in the scene has
those hues); the event list's text. Before the first pose, no vehicle pixel. The intents are
submitted to the station directly (the buttons are tested in test_dashboard_browser.py).
Screenshots go to $RGBLIMP_SCREENSHOTS when set. Timeouts are generous (2 shared cores), never
asserted as speed.
"""

from __future__ import annotations

import io
import math
import os
import shutil
import time

import numpy as np
import pytest

from station.flight.catalogue import OPERATOR_CHOICES
from station.flight.safety import SafetyLimits
from station.runtime.flight_state import Intent, IntentKind
from tests.integration.station_fixtures import live_station, wait_for
from tests.integration.test_dashboard_browser import ARGS, CHROMIUM, TIMEOUT_MS

VIEWPORT = {"width": 1280, "height": 760}

sync_api = pytest.importorskip("playwright.sync_api")
Image = pytest.importorskip("PIL.Image")
if not shutil.which(CHROMIUM):
    pytest.skip(
        "chromium missing: apt-get update && apt-get install -y chromium", allow_module_level=True
    )

PLOTS_JS = "() => Array.from(document.querySelectorAll('.uplot canvas')).map(c => c.toDataURL())"


def _view(page) -> np.ndarray:
    """The 3D view left of the control panel, without viser's corner widgets (the axes gizmo,
    whose centre is yellow, and the notice), (h, w, 3) RGB."""
    png = page.screenshot(clip={"x": 120, "y": 160, "width": 660, "height": 520})
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=int)


def _magenta(page) -> int:
    """Pixels of the plan's hue (red and blue well above green), tinted or not by the fan's
    translucent jet: no other node of the scene has it (walls pink, jet and fan blue, axes
    pure red, green, blue)."""
    r, g, b = np.moveaxis(_view(page), 2, 0)
    return int(((r - g > 60) & (b - g > 60)).sum())


def _yellow(page) -> int:
    """Pixels of the vehicle's moving mass and frame origin (yellow: 240, 200, 0; 236, 236, 0)."""
    r, g, b = np.moveaxis(_view(page), 2, 0)  # shaded: darker, still yellow (not orange)
    return int(((r > 140) & (g > 110) & (b < 60) & (r - g < 70)).sum())


def _shot(page, name: str) -> None:
    where = os.environ.get("RGBLIMP_SCREENSHOTS")
    if where:
        os.makedirs(where, exist_ok=True)
        page.screenshot(path=os.path.join(where, f"{name}.png"))


def _page(pw, url: str):
    browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
    page = browser.new_page(viewport=VIEWPORT)
    page.set_default_timeout(TIMEOUT_MS)
    page.goto(url)
    return browser, page


def test_plots_move_plan_drawn_events_fill_during_a_flight():
    from ui.dashboard_process import DashboardProcess

    # A flight that outlasts a slow page (no arena end; the test ends it by stopping), and
    # lenient link and mocap timeouts: the browser's software rendering shares 2 cores with the
    # station, and an abort for a late pose would end the flight this test watches.
    limits = SafetyLimits(arena_length_m=math.inf, mocap_timeout_s=3.0, link_timeout_s=3.0)
    with live_station(
        controller="mhe-mpc", emulator_args=("--wind", "crosswind-1.0"), max_flight_s=60.0,
        limits=limits,
    ) as (runtime, _vehicle):  # fmt: skip
        dashboard = DashboardProcess(
            runtime, port=0, controllers=OPERATOR_CHOICES, wind="crosswind-1.0"
        )
        dashboard.start()
        try:
            with sync_api.sync_playwright() as pw:
                browser, page = _page(pw, dashboard.url)
                try:
                    page.get_by_text("State: READY").wait_for()
                    page.locator(".uplot canvas").nth(7).wait_for()
                    assert page.locator(".uplot").count() == 8
                    runtime.submit(Intent(IntentKind.ARM))
                    wait_for(runtime, lambda s: s.state == "ARMED", 15, "ARMED")
                    runtime.submit(Intent(IntentKind.RELEASE))
                    wait_for(runtime, lambda s: s.phase == "control", 15, "control")
                    page.get_by_text("Flight timer:").wait_for()
                    first = page.evaluate(PLOTS_JS)
                    plan_px = 0
                    deadline = time.monotonic() + 40
                    while time.monotonic() < deadline and plan_px < 5:
                        page.wait_for_timeout(1000)
                        plan_px = _magenta(page)
                    _shot(page, "in-flight")
                    assert runtime.snapshot().phase == "control", "the flight ended too soon"
                    later = page.evaluate(PLOTS_JS)
                    mass_after = _yellow(page)
                    events = page.locator("pre").first.inner_text()
                    flying_text = page.locator("body").inner_text()
                finally:
                    browser.close()
        finally:
            dashboard.stop()
    assert dashboard.update_errors == 0, dashboard.last_update_error
    assert plan_px >= 5, "no MPC plan drawn in the 3D view"
    assert mass_after > 0, "no moving mass drawn in flight"
    moved = sum(a != b for a, b in zip(first, later, strict=True))
    assert moved >= 6, f"only {moved} of {len(first)} plots changed during the flight"
    for said in ("READY -> ARMED", "Arm acknowledged", "ARMED -> FLYING"):
        assert said in events, events
    assert "Flight timer:" in flying_text and "Lateral limit:" in flying_text
    assert "None" not in flying_text


def test_no_vehicle_drawn_before_the_first_pose():
    from ui.dashboard import Dashboard

    with live_station(mocap_flows=False) as (runtime, _vehicle):
        dashboard = Dashboard(runtime, port=0)
        dashboard.start()
        try:
            wait_for(runtime, lambda s: s.state == "CONNECTED", what="CONNECTED")
            with sync_api.sync_playwright() as pw:
                browser, page = _page(pw, dashboard.url)
                try:
                    page.get_by_text("no mocap received").first.wait_for()
                    page.locator(".uplot canvas").nth(7).wait_for()
                    page.wait_for_timeout(1500)
                    _shot(page, "before-pose")
                    mass = _yellow(page)
                    hidden = not dashboard.scene.blimp.visible  # the node the page was sent
                    text = page.locator("body").inner_text()
                finally:
                    browser.close()
        finally:
            dashboard.stop()
    assert runtime.snapshot().pose_ned is None
    # The pixels see the release pose and the arena; a vehicle drawn at the origin would be out
    # of the initial view, hence also the node's visibility as sent to the page.
    assert hidden and mass == 0, f"{mass} pixels of the vehicle before any pose"
    assert "Mocap: last pose never" in text and "LOST" in text
    assert dashboard.update_errors == 0, dashboard.last_update_error
