"""The operator's controls (ui/controls.py) in Debian's headless Chromium on a real station
against the emulator process: buttons follow the state, confirmations, one browser in control,
Abort from every state, readiness with the vehicle's pose and battery.

Clicks go through viser's page and websocket; the station's snapshot is the judge. Timeouts are
generous (2 shared cores; not speed assertions).
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator
from typing import Any

import pytest

from station.flight.catalogue import OPERATOR_CHOICES
from tests.integration.station_fixtures import live_station, wait_for
from tests.integration.test_dashboard_browser import ARGS, CHROMIUM, SMALL_VIEWPORT, TIMEOUT_MS

sync_api = pytest.importorskip("playwright.sync_api")
expect = sync_api.expect


@contextlib.contextmanager
def _dashboard_in_chromium(runtime) -> Iterator[tuple[Any, Any]]:
    """The dashboard on `runtime` and a headless Chromium; both always stopped, the dashboard
    checked for update errors."""
    from ui.dashboard_process import DashboardProcess

    dashboard = DashboardProcess(runtime, port=0, controllers=OPERATOR_CHOICES)
    dashboard.start()
    try:
        with sync_api.sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            try:
                yield dashboard, browser
            finally:
                browser.close()
    finally:
        dashboard.stop()
    assert dashboard.update_errors == 0, dashboard.last_update_error


def _page(browser):
    page = browser.new_context(viewport=SMALL_VIEWPORT).new_page()
    page.set_default_timeout(TIMEOUT_MS)
    return page


def _button(page, name: str):
    return page.get_by_role("button", name=name, exact=True)


def _confirm(page, what: str) -> None:
    page.get_by_text(f"{what.capitalize()} the vehicle?").wait_for()
    _button(page, f"Confirm {what}").click()


def _arm(runtime, page) -> None:
    """Arm with confirmation; again if the station refused it because a rate dipped out of its
    band meanwhile (2 shared cores, two software-rendered pages: the emulator's mocap can dip)."""
    for _ in range(3):
        expect(_button(page, "Arm")).to_be_enabled()
        _button(page, "Arm").click()
        _confirm(page, "arm")
        with contextlib.suppress(AssertionError):
            wait_for(runtime, lambda s: s.state == "ARMED", timeout=5, what="ARMED")
            return
    raise AssertionError(f"never ARMED: {runtime.snapshot().events}")


def _reset(runtime, page) -> None:
    expect(_button(page, "Reset abort")).to_be_enabled()
    _button(page, "Reset abort").click()
    wait_for(runtime, lambda s: s.device_state == "DISARMED" and s.state != "ABORTED",
             what="reset")  # fmt: skip


def _abort_latches(runtime, page, how: str) -> None:
    if how == "key":
        page.keyboard.press("Escape")
    else:
        _button(page, "ABORT (Esc)").click()
    snap = wait_for(runtime, lambda s: s.state == "ABORTED", what="ABORTED")
    assert snap.abort_reason == "operator abort"
    wait_for(runtime, lambda s: s.device_state == "ABORTED", what="device ABORTED")
    expect(_button(page, "Arm")).to_be_disabled()
    page.get_by_text("abort latched (operator abort); reset it first").first.wait_for()
    assert runtime.snapshot().state == "ABORTED", "the abort latches"


def test_controls_follow_the_state_confirm_hand_over_and_abort_from_every_state():
    with (
        live_station() as (runtime, _vehicle),
        _dashboard_in_chromium(runtime) as (dashboard, browser),
    ):
        wait_for(runtime, lambda s: s.state == "READY", timeout=20, what="READY")
        first = _page(browser)
        first.goto(dashboard.url)
        first.get_by_text("you hold control").wait_for()
        second = _page(browser)
        second.goto(dashboard.url)
        second.get_by_text("Take control to fly from here").first.wait_for()

        # Release is disabled before Arm, with the state machine's reason.
        expect(_button(first, "Release")).to_be_disabled()
        first.get_by_text("release refused: state is READY, not ARMED").wait_for()
        expect(_button(first, "Arm")).to_be_enabled()
        # The watching browser cannot arm: disabled, and a click sends nothing.
        expect(_button(second, "Arm")).to_be_disabled()
        expect(_button(second, "ABORT (Esc)")).to_be_enabled()

        # A cancelled confirmation sends nothing.
        _button(first, "Arm").click()
        first.get_by_text("Arm the vehicle?").wait_for()
        _button(first, "Cancel").click()
        first.get_by_text("arm cancelled: nothing sent").wait_for()
        time.sleep(0.5)
        snap = runtime.snapshot()
        assert snap.state == "READY" and snap.device_state == "DISARMED", snap
        assert dashboard.controls.cancelled == 1

        # Abort from READY, latched, reset.
        _abort_latches(runtime, first, "click")
        _reset(runtime, first)
        wait_for(runtime, lambda s: s.state == "READY", what="READY again")

        # Control handed over: the second browser arms, the first is told.
        _button(second, "Take control").click()
        first.get_by_text("control handed over to browser #").wait_for()
        expect(_button(first, "Arm")).to_be_disabled()
        expect(_button(second, "Arm")).to_be_enabled()
        _arm(runtime, second)
        expect(_button(second, "Release")).to_be_enabled()
        # Abort from ARMED, from the watching browser.
        _abort_latches(runtime, first, "click")
        _reset(runtime, second)
        wait_for(runtime, lambda s: s.state == "READY", what="READY after ARMED")

        _arm(runtime, second)
        _button(second, "Release").click()
        _confirm(second, "release")
        start = wait_for(runtime, lambda s: s.state == "FLYING", what="FLYING")
        x0 = start.pose_ned[0]
        wait_for(runtime, lambda s: s.pose_ned[0] > x0 + 0.3, what="gliding")
        # Abort from FLYING with the hotkey, mid-glide.
        _abort_latches(runtime, second, "key")
        _reset(runtime, second)
        # Reset mid-glide: connected, every rate in band, and still not READY.
        time.sleep(0.5)
        snap = runtime.snapshot()
        assert snap.state == "CONNECTED", snap.state
        assert any("not on the releaser" in r for r in snap.readiness_reasons), snap
        expect(_button(second, "Arm")).to_be_disabled()
        second.get_by_text("not on the releaser").first.wait_for()
    (none, first_holder), (was, taker) = dashboard.controls.handovers
    assert none is None and was == first_holder and taker != first_holder


def test_readiness_refuses_a_displaced_vehicle_and_a_low_battery_with_the_reasons(tmp_path):
    faults = tmp_path / "faults.toml"
    faults.write_text("battery_drop_v = 0.8\nstart_offset_ned_m = [0.6, 0.2, 0.0]\n")
    with live_station(emulator_args=("--faults", str(faults))) as (runtime, _vehicle):
        snap = wait_for(
            runtime,
            lambda s: s.rates_hz.get("mocap", 0) > 30 and len(s.readiness_reasons) == 2,
            timeout=20,
            what="the vehicle's two reasons",
        )
        assert snap.state == "CONNECTED"
        off, battery = snap.readiness_reasons
        assert off.startswith("not on the releaser: the vehicle is at x +0.6"), off
        assert battery.startswith("battery 3.30 V, below the vehicle's 3.6 V"), battery
        with _dashboard_in_chromium(runtime) as (_dashboard, browser):
            page = _page(browser)
            page.goto(_dashboard.url)
            page.get_by_text("you hold control").wait_for()
            expect(_button(page, "Arm")).to_be_disabled()
            page.get_by_text("battery 3.30 V, below").first.wait_for()
            page.get_by_text("not on the releaser").first.wait_for()
            _abort_latches(runtime, page, "click")  # from CONNECTED too
