"""A turned releaser from the command line, as a lab uses it in a steady side wind: fly once,
fit the map, `rgblimp wind-map show` suggests the release heading, the arena file takes it, and
both the lockstep and the real-time flight start from it (the emulator in the turned releaser,
readiness expecting it there)."""

from __future__ import annotations

import json

from station.params.arena import arenas_dir
from tests.integration.cli import ROOT, rgblimp

SIDE_WIND = str(ROOT / "examples/winds/uniform-0.7-to-090.toml")


def _arena(tmp_path, name: str, heading_deg: float, lab: str = "paper") -> str:
    """The shipped arena with a controlled take-off, turned to `heading_deg`, named `lab`."""
    text = (arenas_dir() / "paper.toml").read_text(encoding="utf-8")
    for old, new in (
        ('\nname = "paper"', f'\nname = "{lab}"'),
        ('\ntakeoff_mode = "hold" ', '\ntakeoff_mode = "controlled" '),
        ("\nheading_deg = 0.0 ", f"\nheading_deg = {heading_deg} "),
    ):
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return str(path)


def _json(*args: str) -> dict:
    result = rgblimp(*args, "--json")
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


def test_show_suggests_the_heading_and_the_turned_arena_flies_the_side_wind(tmp_path):
    along = _arena(tmp_path, "along.toml", 0.0, lab="side-lab")
    log, wind_map = tmp_path / "first.mcap", tmp_path / "side.npz"
    first = _json("fly", "--lockstep", "--controller", "mhe-mpc-track", "--arena", along,
                  "--wind-file", SIDE_WIND, "--log", str(log))  # fmt: skip
    assert first["release_heading_deg"] == 0.0 and first["track"][0]["heading_deg"] == 0.0
    _json("wind-map", "fit", str(log), "--out", str(wind_map), "--arena", along)

    # The map's arena is the lab's own: without its file there is no releaser to look at.
    unnamed = rgblimp("wind-map", "show", str(wind_map))
    assert unnamed.returncode == 0, unnamed.stderr
    assert "give --arena FILE (arena 'side-lab' is not a shipped one)" in unnamed.stdout
    assert _json("wind-map", "show", str(wind_map))["release"] is None

    shown = _json("wind-map", "show", str(wind_map), "--arena", along)
    release = shown["release"]
    assert release["position_ned_m"] == [0.0, 0.0, -1.5]
    assert release["wind_ned_mps"][1] > 0.4 and release["confidence"] >= 0.5
    assert release["heading_deg"] == -45.0
    text = rgblimp("wind-map", "show", str(wind_map), "--arena", along).stdout
    assert "towards 90°" in text and "release heading -45° (release.heading_deg)" in text

    turned = _arena(tmp_path, "turned.toml", release["heading_deg"])
    flown = _json("fly", "--lockstep", "--controller", "mhe-mpc-track", "--arena", turned,
                  "--wind-file", SIDE_WIND)  # fmt: skip
    assert flown["release_heading_deg"] == -45.0
    assert abs(flown["track"][0]["heading_deg"] + 45.0) < 0.5
    assert flown["exit_reason"] == "arena-end" and abs(flown["metrics"]["final_y_m"]) < 0.2


def test_a_real_time_flight_starts_in_the_turned_releaser(tmp_path):
    turned = _arena(tmp_path, "turned.toml", -45.0)
    report = _json("fly", "--controller", "pid", "--arena", turned, "--duration", "2",
                   "--linger", "0", "--no-dashboard")  # fmt: skip
    # READY only with the vehicle at the release heading: the emulator put it there.
    assert report["exit_reason"] == "time-limit", report["station"]
    assert report["release_heading_deg"] == -45.0
    assert abs(report["track"][0]["heading_deg"] + 45.0) < 2.0


def test_a_releaser_turned_past_90_deg_is_a_worded_error(tmp_path):
    bad = _arena(tmp_path, "bad.toml", 120.0)
    for args in (("fly", "--lockstep"), ("fly", "--no-dashboard", "--duration", "1")):
        result = rgblimp(*args, "--arena", bad)
        assert result.returncode == 2, result.stderr
        assert "release.heading_deg must be within ±90" in result.stderr
        assert "Traceback" not in result.stderr
