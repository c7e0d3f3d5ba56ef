"""The arena file (station/params/arena.py): the experiment's constants as data, read strictly."""

from __future__ import annotations

import numpy as np
import pytest

from station.common.settings import SettingsError
from station.flight.safety import SafetyLimits
from station.params.arena import arenas_dir, load_arena, paper_arena
from station.simulation.lockstep import FlightSettings
from station.simulation.winds import wind_field

PAPER = (arenas_dir() / "paper.toml").read_text()


def test_the_paper_arena_holds_the_papers_numbers():
    a = paper_arena()
    assert (a.limits.length_m, a.limits.lateral_limit_m, a.release.altitude_m) == (6.0, 2.0, 1.5)
    assert a.release.takeoff_thrust_gf == 10.0
    assert a.fans.crosswind.position_ned_m == (3.0, -2.0, -1.5)
    assert a.fans.headwind.direction == (-1.0, 0.0)


def test_every_default_of_the_flight_comes_from_it():
    a, limits, flight = paper_arena(), SafetyLimits(), FlightSettings()
    assert limits.lateral_limit_m == a.limits.lateral_limit_m
    assert limits.arena_length_m == flight.arena_length_m == a.limits.length_m
    assert limits.altitude_max_m == a.limits.ceiling_m and limits.floor_m == a.limits.landed_m
    assert flight.start_altitude_m == a.release.altitude_m
    assert flight.takeoff_thrust_gf == a.release.takeoff_thrust_gf


def _write(tmp_path, text: str):
    path = tmp_path / "arena.toml"
    path.write_text(text)
    return path


def test_a_labs_arena_moves_the_limits_and_the_fans(tmp_path):
    text = PAPER.replace("lateral_limit_m = 2.0", "lateral_limit_m = 1.2").replace(
        "position_m = [3.0, -2.0, 1.5]", "position_m = [2.0, -1.5, 1.2]"
    )
    arena = load_arena(_write(tmp_path, text))
    assert SafetyLimits.of(arena).lateral_limit_m == 1.2
    assert FlightSettings.in_arena(arena).lateral_limit_m == 1.2
    moved, paper = wind_field("crosswind-1.0", arena=arena), wind_field("crosswind-1.0")
    # 2 m in front of the fan, at its height: the nominal speed, wherever the fan stands.
    assert moved.mean_wind_at(np.array([2.0, 0.5, -1.2]))[1] == pytest.approx(1.0)
    assert paper.mean_wind_at(np.array([2.0, 0.5, -1.2]))[1] < 0.9


def test_the_take_off_mode_is_read_and_sets_the_flights_hold(tmp_path):
    paper = paper_arena()
    assert paper.release.takeoff_mode == "hold" and paper.hold_s == paper.release.takeoff_s == 1.0
    assert FlightSettings().rules().hold_s == 1.0
    text = PAPER.replace('takeoff_mode = "hold"', 'takeoff_mode = "controlled"')
    arena = load_arena(_write(tmp_path, text))
    assert arena.release.takeoff_mode == "controlled" and arena.hold_s == 0.0
    rules = FlightSettings.in_arena(arena).rules()
    assert rules.takeoff_mode == "controlled" and rules.hold_s == 0.0
    path = _write(tmp_path, PAPER.replace('takeoff_mode = "hold"', 'takeoff_mode = "steer"'))
    with pytest.raises(SettingsError, match=r"arena.toml.*takeoff_mode.*'hold', 'controlled'"):
        load_arena(path)


def test_a_wrong_key_or_an_impossible_arena_is_refused_with_the_file_and_key(tmp_path):
    path = _write(tmp_path, PAPER.replace("ceiling_m = 3.5", "ceilng_m = 3.5"))
    with pytest.raises(SettingsError, match=r"arena.toml.*limits\.ceilng_m"):
        load_arena(path)
    path = _write(tmp_path, PAPER.replace("altitude_m = 1.5", "altitude_m = 0.01"))
    with pytest.raises(SettingsError, match="landed_m < release.altitude_m"):
        load_arena(path)
    with pytest.raises(SettingsError, match="unknown arena 'gym'"):
        load_arena("gym")
