"""The dashboard in a real headless Chromium (Debian's, driven by playwright) on a real station.

The station runs against the emulator process with its mocap stream sent elsewhere, so it is
connected but not ready. The dashboard runs in its own process, as `rgblimp fly` and `rgblimp
station` run it (ui/dashboard_process.py). Clicks go through viser's own page and websocket; the
station's snapshot is the judge. Timeouts are generous: the first click on a viser page can take
several seconds on 2 cores while the page renders (not a speed assertion).
"""

from __future__ import annotations

import shutil

import pytest

from station.flight.catalogue import OPERATOR_CHOICES
from tests.integration.station_fixtures import live_station, wait_for

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ARGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]  # fmt: skip
TIMEOUT_MS = 60_000
SMALL_VIEWPORT = {"width": 640, "height": 480}
"""For the pages that judge the controls and texts, not the 3D view's pixels. Software-rendered
WebGL redraws the scene every frame, and at playwright's default 1280x720 a dashboard page drew
3 frames a second here; at 640x480 5 to 7, so each click, which waits for frames, is that much
sooner. Wider than 576 px: viser keeps its desktop layout (the control panel beside the view)."""

sync_api = pytest.importorskip("playwright.sync_api")
if not shutil.which(CHROMIUM):
    pytest.skip(
        "chromium missing: apt-get update && apt-get install -y chromium", allow_module_level=True
    )


def test_dashboard_shows_state_refuses_arm_with_reason_abort_latches_and_resets():
    from ui.dashboard_process import DashboardProcess

    with live_station(mocap_flows=False) as (runtime, _vehicle):
        dashboard = DashboardProcess(runtime, port=0, controllers=OPERATOR_CHOICES)
        dashboard.start()
        try:
            wait_for(runtime, lambda s: s.state == "CONNECTED", what="CONNECTED")
            with sync_api.sync_playwright() as pw:
                browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
                try:
                    page = browser.new_page(viewport=SMALL_VIEWPORT)
                    page.set_default_timeout(TIMEOUT_MS)
                    page.goto(dashboard.url)
                    page.get_by_text("State: CONNECTED").wait_for()
                    page.get_by_text("no mocap received").first.wait_for()

                    # Arm is disabled, with the station's reason beside it.
                    arm = page.get_by_role("button", name="Arm", exact=True)
                    sync_api.expect(arm).to_be_disabled()
                    page.get_by_text("arm refused: not READY (no mocap received").first.wait_for()
                    assert runtime.snapshot().state == "CONNECTED"

                    page.get_by_role("button", name="ABORT (Esc)", exact=True).click()
                    snap = wait_for(runtime, lambda s: s.state == "ABORTED", what="ABORTED")
                    assert snap.abort_reason == "operator abort"
                    page.get_by_text("State: ABORTED").wait_for()
                    wait_for(runtime, lambda s: s.device_state == "ABORTED", what="device abort")

                    page.get_by_role("button", name="Reset abort", exact=True).click()
                    wait_for(runtime, lambda s: s.device_state == "DISARMED", what="device reset")
                    assert runtime.snapshot().state == "CONNECTED"
                    page.get_by_text("State: CONNECTED").wait_for()
                finally:
                    browser.close()
            assert dashboard.intents == 2, "Abort and Reset abort, across the process boundary"
        finally:
            dashboard.stop()
        assert dashboard.update_errors == 0, dashboard.last_update_error
