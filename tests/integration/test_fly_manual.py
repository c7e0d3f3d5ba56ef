"""`rgblimp fly --manual` as an operator uses it: the dashboard in Debian's headless Chromium,
Arm and Release confirmed, "Fly again" in another wind without restarting the process, each
flight reported on its own; and a session nobody flies ends saying why, exit 1."""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import time

import pytest

from tests.integration.test_dashboard_browser import ARGS, CHROMIUM, SMALL_VIEWPORT, TIMEOUT_MS

sync_api = pytest.importorskip("playwright.sync_api")
expect = sync_api.expect
FLY = [sys.executable, "-m", "station.cli", "fly", "--manual", "--controller", "pid"]


def test_a_manual_session_nobody_flies_says_why_it_ends_and_fails():
    result = subprocess.run(
        [*FLY, "--no-dashboard", "--wait", "2", "--json"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert result.returncode == 1, result.stderr
    report = json.loads(result.stdout)
    assert report["flights"] == [] and report["exit_reason"] == "not flown"
    why = "stopped after 2 s (--wait) without a release; 0 flights flown"
    assert report["manual_end"] == why
    assert f"rgblimp fly --manual: {why}" in result.stderr


def _dashboard_url(proc: subprocess.Popen, timeout_s: float = 60.0) -> str:
    deadline = time.monotonic() + timeout_s
    seen = []
    while time.monotonic() < deadline:
        readable, _, _ = select.select([proc.stderr], [], [], 0.5)
        if readable:
            line = proc.stderr.readline()
            seen.append(line)
            if line.startswith("dashboard: "):
                return line.split(" ", 1)[1].strip()
    raise AssertionError(f"no dashboard URL: {''.join(seen)}")


def _fly_once(page) -> None:
    button = page.get_by_role("button", name="Arm", exact=True)
    expect(button).to_be_enabled(timeout=TIMEOUT_MS)
    button.click()
    page.get_by_role("button", name="Confirm arm", exact=True).click()
    release = page.get_by_role("button", name="Release", exact=True)
    expect(release).to_be_enabled(timeout=TIMEOUT_MS)
    release.click()
    page.get_by_role("button", name="Confirm release", exact=True).click()
    page.get_by_role("heading", name="ENDED", exact=True).wait_for()


def test_fly_again_in_another_wind_without_restarting_and_each_flight_reported():
    proc = subprocess.Popen(
        [*FLY, "--duration", "2.5", "--wait", "120", "--dashboard-port", "0", "--json"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )  # fmt: skip
    try:
        url = _dashboard_url(proc)
        with sync_api.sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            try:
                page = browser.new_page(viewport=SMALL_VIEWPORT)
                page.set_default_timeout(TIMEOUT_MS)
                page.goto(url)
                page.get_by_text("you hold control").wait_for()
                _fly_once(page)
                fans_before = page.locator("p").filter(has_text="Fans:").first.inner_text()
                again = page.get_by_role("button", name="Fly again", exact=True)
                expect(again).to_be_enabled()
                page.get_by_label("Wind (next flight)").click()
                page.get_by_role("option", name="crosswind-0.5", exact=True).click()
                again.click()
                _fly_once(page)
                fans_after = page.locator("p").filter(has_text="Fans:").first.inner_text()
            finally:
                browser.close()
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err[-3000:]
    report = json.loads(out)
    flights = report["flights"]
    assert [f["wind"] for f in flights] == ["calm", "crosswind-0.5"], err[-3000:]
    for flight in flights:
        track = flight["track"]
        assert track[0]["t_s"] == 0.0 and abs(track[0]["x_m"]) < 0.15, "starts on the releaser"
        assert flight["exit_reason"] == "time-limit" and track[-1]["t_s"] <= 2.6
    assert report["track"] == flights[-1]["track"] and report["wind"] == "crosswind-0.5"
    assert report["manual_end"] == "stopped by SIGTERM"
    assert "fly again: the emulated vehicle restarted in wind crosswind-0.5" in err
    # The scene draws the new wind's fan (it kept the first wind's before).
    assert fans_before == "Fans: none in this wind", fans_before
    assert fans_after == "Fans: crosswind-0.5 at x 3.0 m, y -2.0 m", fans_after
