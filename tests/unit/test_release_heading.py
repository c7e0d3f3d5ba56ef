"""The releaser's heading (station/params/arena.py, `release.heading_deg`): the rule that
suggests one for a wind, the arena file's check, readiness, the lockstep start, and a flight
it saves."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from station.common.settings import SettingsError
from station.experiments import track_bench
from station.experiments.campaign import TrialSpec, plan, settings_of
from station.params.arena import arenas_dir, load_arena, paper_arena, release_heading_deg
from station.params.vehicle import load_vehicle
from station.problems.ocp import MpcSettings, track_mpc_settings
from station.runtime.readiness import ReadinessRules, VehicleCheck, vehicle_reasons
from station.simulation.lockstep import FlightSettings

SIDE_WIND = str(Path(__file__).resolve().parents[2] / "examples/winds/uniform-0.7-to-090.toml")


def _towards(deg: float, speed: float = 0.7) -> list[float]:
    a = math.radians(deg)
    return [speed * math.cos(a), speed * math.sin(a), 0.0]


@pytest.mark.parametrize(
    ("towards", "heading"),
    [
        (90, -45.0),  # from −y, broadside: the nose into it, as far as the limit
        (270, 45.0),
        (60, -45.0),  # from behind the beam, more than 45° off the tail
        (300, 45.0),
        (105, -45.0),  # from 75° off the nose: abeam, with 15° to spare
        (255, 45.0),
        (110, 0.0),  # from ahead of that: along +x already flies
        (150, 0.0),
        (0, 0.0),  # a tailwind
        (45, 0.0),  # from 45° off the tail: turning only brings it broadside
        (315, 0.0),
        (180, 0.0),  # a headwind
    ],
)
def test_the_nose_turns_into_a_wind_from_abeam_or_behind_it(towards, heading):
    assert release_heading_deg(_towards(towards)) == pytest.approx(heading, abs=1e-9)


def test_calm_air_and_a_narrower_limit():
    assert release_heading_deg([0.0, 0.03, 0.0]) == 0.0
    assert release_heading_deg(_towards(90, 0.3), max_turn_deg=20.0) == -20.0
    # Its default limit is the track MPC's crab limit: the release asks no more crab than that.
    assert track_mpc_settings().max_crab_deg == MpcSettings().max_crab_deg == 45.0
    assert release_heading_deg(_towards(90)) == -MpcSettings().max_crab_deg


def test_an_arena_file_turned_past_90_deg_is_refused_in_words(tmp_path):
    text = (arenas_dir() / "paper.toml").read_text(encoding="utf-8")  # one line changed below
    assert "\nheading_deg = 0.0 " in text
    turned = tmp_path / "turned.toml"
    turned.write_text(text.replace("\nheading_deg = 0.0 ", "\nheading_deg = -45.0 "), "utf-8")
    assert load_arena(turned).release.heading_deg == -45.0
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("\nheading_deg = 0.0 ", "\nheading_deg = 120.0 "), "utf-8")
    with pytest.raises(SettingsError, match=r"release\.heading_deg must be within ±90.*120"):
        load_arena(bad)


def _turned(heading_deg: float, takeoff_mode: str = "controlled"):
    arena = paper_arena()
    release = dataclasses.replace(arena.release, heading_deg=heading_deg, takeoff_mode=takeoff_mode)
    return dataclasses.replace(arena, release=release)


def test_readiness_expects_the_vehicle_at_the_release_heading():
    arena = _turned(-45.0)
    rules = ReadinessRules.of(arena, load_vehicle("rgblimp-q").battery)
    assert rules.release_psi_rad == pytest.approx(math.radians(-45.0))

    def reasons(psi_deg: float) -> list[str]:
        pose = (0.0, 0.0, -1.5, 0.0, 0.0, math.radians(psi_deg))
        return vehicle_reasons(VehicleCheck(pose, 0.01, 4.0), rules)

    assert reasons(-40.0) == []
    [reason] = reasons(0.0)
    assert "45 deg off the release heading" in reason


def test_the_lockstep_flight_and_each_campaign_trial_start_at_the_release_heading():
    arena = _turned(-45.0)
    assert FlightSettings.in_arena(arena).release_yaw_rad == pytest.approx(math.radians(-45.0))
    assert FlightSettings.in_arena(paper_arena()).release_yaw_rad == 0.0
    params = load_vehicle("rgblimp-q")
    yaws = [
        settings_of(spec, params).release_yaw_rad
        for spec in plan(["pid"], ["calm"], 5, 0, arena=arena)
    ]
    # The releaser's jitter (1° standard deviation) around its heading, not around +x.
    assert np.allclose(np.degrees(yaws), -45.0, atol=4.0)
    assert len(set(yaws)) == 5


def test_turned_into_a_side_wind_the_track_mpc_holds_the_line_it_lost_broadside():
    """Campaign trial 0 of seed 0 in a steady 0.7 m/s wind towards +y, controlled take-off:
    released along +x it is blown out of the corridor; released at the heading the rule
    suggests for that wind it ends on the line."""
    suggested = track_bench.heading_for("into-wind", SIDE_WIND)
    assert suggested == -45.0
    results = {}
    for heading in (0.0, suggested):
        [spec] = plan(["mhe-mpc-track"], [SIDE_WIND], 1, 0, arena=_turned(heading))
        assert isinstance(spec, TrialSpec)
        results[heading] = track_bench.fly(spec)
    assert results[0.0]["exit_reason"] == "lateral-limit"
    turned = results[suggested]
    assert turned["exit_reason"] == "arena-end" and turned["in_corridor"]
    assert abs(turned["final_y_m"]) < 0.2


def test_the_benchs_winds_around_are_the_shipped_files_and_bad_options_are_refused(tmp_path):
    """`track_bench --around 0.7,45` writes the eight directions of examples/winds/: the same
    names (which seed the trials) and the same winds."""
    written = [Path(p) for p in track_bench.uniform_winds(0.7, 45.0, tmp_path)]
    shipped = Path(SIDE_WIND).parent
    assert [p.name for p in written] == [f"uniform-0.7-to-{d:03d}.toml" for d in range(0, 360, 45)]
    for path in written:
        [line] = [t for t in path.read_text().splitlines() if t.startswith("velocity_ned_mps")]
        assert line in (shipped / path.name).read_text(encoding="utf-8").splitlines()
    for bad in (["--around", "0"], ["--around", "0.7,0"], ["--release-heading", "100"]):
        with pytest.raises(SystemExit) as exit_info:
            track_bench.main(bad)
        assert exit_info.value.code == 2
