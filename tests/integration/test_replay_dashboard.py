"""`rgblimp replay`: the dashboard over a real flight log, in Debian's headless Chromium.

The log is a real one: `rgblimp fly --lockstep --log` of a short crosswind flight (MHE-MPC). The
replay server is the command's own parts (station/runtime/replay.py, ui/dashboard.py) in this
process on a free port, so the test reads the server's scene beside the page. Seeks are made
with the page's slider (a click on its track); what is shown is checked against the log as the
`mcap` reader gives it, not against the replay's own reconstruction. The command itself is run
for its errors and its Ctrl-C. Screenshots go to $RGBLIMP_SCREENSHOTS when set.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import urllib.request

import numpy as np
import pytest

from station.runtime.flight_log import read_log
from tests.integration.cli import rgblimp
from tests.integration.test_dashboard_browser import ARGS, CHROMIUM, TIMEOUT_MS


@pytest.fixture(scope="module")
def flight_log(tmp_path_factory):
    log = tmp_path_factory.mktemp("replay") / "crosswind.mcap"
    result = rgblimp("fly", "--lockstep", "--wind", "crosswind-1.0", "--duration", "3",
                      "--log", str(log))  # fmt: skip
    assert result.returncode == 0, result.stderr
    return log


def _recorded_pose(records, t_s: float) -> list[float]:
    """The log's last /mocap pose at or before t_s, straight from the reader (a lockstep tick
    can log two poses at its time: the later one is what the station had)."""
    poses = [r for r in records["/mocap"] if r["pose_ned"] and r["t_s"] <= t_s + 1e-9]
    return poses[-1]["pose_ned"]


def _shot(page, name: str) -> None:
    where = os.environ.get("RGBLIMP_SCREENSHOTS")
    if where:
        os.makedirs(where, exist_ok=True)
        page.screenshot(path=os.path.join(where, f"{name}.png"))


def _seek(page, panel, fraction: float) -> float:
    """Click the slider's track at `fraction` of its length; the time the server took (the
    page may also send the old value on the click: wait for the new one)."""
    seeks, before = panel.seeks, float(panel.slider.value)
    box = page.locator(".mantine-Slider-root").first.bounding_box()
    page.mouse.click(box["x"] + fraction * box["width"], box["y"] + box["height"] / 2)
    for _ in range(100):
        if panel.seeks > seeks and abs(float(panel.slider.value) - before) > 0.05:
            break
        page.wait_for_timeout(100)
    assert panel.seeks > seeks, "the slider's move never reached the server"
    page.wait_for_timeout(300)  # any later message of the same click
    return float(panel.slider.value)


def test_the_slider_seeks_the_pose_plots_and_scene_of_a_real_log(flight_log):
    sync_api = pytest.importorskip("playwright.sync_api")
    if not shutil.which(CHROMIUM):
        pytest.skip("chromium missing: apt-get update && apt-get install -y chromium")
    from station.params.vehicle import load_vehicle
    from station.runtime.replay import LogReplay, load_recording
    from ui.dashboard import Dashboard
    from ui.replay import pose_text
    from ui.scene import zup_from_ned

    records = read_log(flight_log)
    replay = LogReplay(load_recording(flight_log), params=load_vehicle("rgblimp-q"))
    dashboard = Dashboard(replay, port=0, replay=replay)
    dashboard.start()
    panel = dashboard.replay_panel
    try:
        with sync_api.sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            page.set_default_timeout(TIMEOUT_MS)
            try:
                page.goto(dashboard.url)
                page.get_by_text("Log time (s)").wait_for()
                page.locator(".uplot canvas").nth(7).wait_for()
                charts = page.locator(".uplot").count()
                body = page.locator("body").inner_text()
                buttons = {b.inner_text().strip() for b in page.get_by_role("button").all()}
                page.get_by_role("button", name="Play").click()
                page.wait_for_function("() => true")
                for _ in range(100):
                    if replay.clock.position() > replay.recording.start_s + 0.5:
                        break
                    page.wait_for_timeout(100)
                page.get_by_role("button", name="Pause").click()
                page.wait_for_timeout(300)
                paused_at = replay.clock.position()
                page.wait_for_timeout(700)
                still = replay.clock.position()
                seen = {}
                for name, fraction in (("late", 0.8), ("early", 0.35)):  # forward, then back
                    t = _seek(page, panel, fraction)
                    expected = _recorded_pose(records, t)
                    page.get_by_text(f"Log time {t:.2f} s").wait_for()
                    page.get_by_text(pose_text(replay.snapshot_at(t))).wait_for()
                    page.wait_for_timeout(800)  # a few dashboard updates after the seek
                    _shot(page, f"replay-{name}")
                    snap = replay.snapshot()
                    scene = dashboard.scene
                    seen[name] = (t, expected, snap, tuple(scene.blimp.position),
                                  dashboard.plots.history.last_t_s,
                                  dashboard.plots.history.columns()[:, 0].min(),
                                  page.locator("body").inner_text(),
                                  np.array(scene.wind_hat.points)[:, 0])  # fmt: skip
            finally:
                browser.close()
    finally:
        dashboard.stop()
    assert dashboard.update_errors == 0, dashboard.last_update_error
    assert charts == 8, "the replay shows the live dashboard's eight plots"
    assert {"Play", "Pause"} <= buttons, buttons
    assert not buttons & {"ABORT (Esc)", "Arm", "Release", "Reset abort", "Take control"}
    assert "Controls: none in replay." in body
    assert paused_at > replay.recording.start_s + 0.3, "Play did not move the replay"
    assert still == paused_at, "Pause did not stop the replay"
    (t_late, *_), (t_early, *_) = seen["late"], seen["early"]
    assert t_late > t_early + 1.0
    first_estimate = next(r for r in records["/estimate"] if r["t_s"] >= 0.0)
    for t, expected, snap, node, last_row, first_row, text, arrows in seen.values():
        assert snap.t_s == pytest.approx(t)
        assert snap.pose_ned == pytest.approx(expected, abs=1e-9)
        x, y, down = expected[:3]
        assert f"x {x:.3f} m, y {y:+.3f} m, altitude {-down:.3f} m" in text
        assert np.allclose(node, zup_from_ned(expected), atol=1e-6), "the 3D vehicle is elsewhere"
        assert t - 0.03 < last_row <= t + 1e-9, "the plots do not end at the slider's time"
        assert first_row == pytest.approx(replay.recording.start_s, abs=0.03)
        # The wind map: from the release (no gap after a seek forward) to the pose (nothing
        # beyond it after a seek back), an arrow every 0.3 m flown.
        assert np.allclose(arrows[0], zup_from_ned(first_estimate["p_ned_m"]), atol=0.05)
        assert arrows[:, 0].max() <= x + 1e-6 and arrows[:, 0].max() > x - 0.35
        assert len(arrows) >= int(x / 0.35)
    # The early seek came after the late one: the plots started afresh, no row after it.
    assert seen["early"][4] < t_late


def test_the_command_serves_until_ctrl_c_and_refuses_what_is_no_flight_log(flight_log, tmp_path):
    missing = rgblimp("replay", str(tmp_path / "none.mcap"), timeout=60)
    assert missing.returncode == 2 and "no such flight log" in missing.stderr
    text = tmp_path / "notes.mcap"
    text.write_text("hello\n")
    junk = rgblimp("replay", str(text), timeout=60)
    assert junk.returncode == 2 and "not an MCAP flight log" in junk.stderr
    speed = rgblimp("replay", str(flight_log), "--speed", "0", timeout=60)
    assert speed.returncode == 2 and "--speed" in speed.stderr
    wind = rgblimp("replay", str(flight_log), "--wind", "hurricane", timeout=60)
    assert wind.returncode == 2 and "--wind" in wind.stderr and "hurricane" in wind.stderr
    for result in (missing, junk, speed, wind):
        assert "Traceback" not in result.stderr
    child = subprocess.Popen(
        [sys.executable, "-m", "station.cli", "replay", str(flight_log), "--dashboard-port", "0",
         "--wind", "crosswind-1.0"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        lines = [child.stdout.readline() for _ in range(2)]
        url = lines[1].split("dashboard: ", 1)[1].strip()
        with urllib.request.urlopen(url, timeout=30) as page:
            assert page.status == 200
        child.send_signal(signal.SIGINT)
        _, err = child.communicate(timeout=30)
    finally:
        child.kill()
    assert lines[0].startswith(f"replay of {flight_log}"), lines
    assert child.returncode == 130 and "Traceback" not in err, err
