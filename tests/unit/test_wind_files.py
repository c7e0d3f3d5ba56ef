"""Wind files (station/simulation/winds.py): one format for fly, bench, compare, tune, campaign."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sim_device.wind import Gust, WindScenarioError
from station.commands.winds import check_wind
from station.common.errors import UserError
from station.simulation.winds import load_wind_file, scenario_label, wind_field

POINTS = [np.array(p, dtype=float) for p in ([3.0, 0.0, -1.5], [3.2, 0.3, -1.4], [1.0, -1.0, -1.0])]


def _write(tmp_path, text: str, name: str = "w.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return str(path)


def test_a_file_with_the_arenas_crosswind_fan_blows_exactly_the_named_scenario(tmp_path):
    path = _write(tmp_path, '[[fan]]\nspeed_mps = 1.0\nsite = "crosswind"\n')
    for seed in (0, 7):
        named, filed = wind_field("crosswind-1.0", seed), wind_field(path, seed)
        for p in POINTS:
            for t in (0.0, 1.3, 4.0):
                assert np.array_equal(named.wind_at(p, t), filed.wind_at(p, t))


def test_uniform_fans_and_gusts_add_up(tmp_path):
    path = _write(
        tmp_path,
        """
name = "mix"
[[uniform]]
velocity_ned_mps = [0.1, 0.2, 0.0]
[[fan]]
speed_mps = 0.8
position_ned_m = [2.0, -2.0, -1.5]
direction_ned = [0.0, 2.0]
[[gust]]
velocity_ned_mps = [0.0, -0.5, 0.0]
time_window_s = [2.0, 3.0]
""",
    )
    field = wind_field(path, 0)
    # Far from the fan, outside the gust: only the uniform wind.
    assert np.allclose(field.wind_at(np.array([5.5, 1.9, -0.2]), 0.0), [0.1, 0.2, 0.0], atol=1e-6)
    # Inside the gust's window it adds.
    assert np.allclose(field.wind_at(np.array([5.5, 1.9, -0.2]), 2.5), [0.1, -0.3, 0.0], atol=1e-6)
    # In front of the fan it blows +y (its direction is normalised).
    assert field.wind_at(np.array([2.0, 0.0, -1.5]), 0.0)[1] > 0.6
    assert scenario_label(path) == "mix"


def test_a_gust_in_space_has_smooth_edges():
    gust = Gust((0.0, 1.0, 0.0), x_window_m=(2.0, 3.0), ramp_m=0.2)
    ys = [gust.wind_at(np.array([x, 0.0, 0.0]), 0.0)[1] for x in (1.7, 1.9, 2.0, 2.5, 3.1, 3.3)]
    assert ys[0] == 0.0 and 0.0 < ys[1] < 1.0 and ys[2] == ys[3] == 1.0
    assert 0.0 < ys[4] < 1.0 and ys[5] == 0.0


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("[[fan]]\nspeed_mps = 1.0\n", "needs position_ned_m and direction_ned"),
        ('[[fan]]\nspeed_mps = 1.0\nsite = "crosswind"\nposition_ned_m = [0, 0, 0]\n', "give site"),
        ('[[fan]]\nspeed_mps = 1.0\nsite = "upwind"\n', "site"),
        ("[[uniform]]\nvelocity = [0, 0, 0]\n", "unknown key 'uniform[0].velocity'"),
        ("[[gust]]\nvelocity_ned_mps = [0, 1, 0]\ntime_window_s = [3, 2]\n", "start < end"),
        ('[[fan]]\nspeed_mps = -1.0\nsite = "headwind"\n', "fan speed"),
        ("[[fan]\n", "not valid TOML"),
    ],
)
def test_a_malformed_wind_file_is_refused_naming_what_is_wrong(tmp_path, text, words):
    path = _write(tmp_path, text)
    with pytest.raises(WindScenarioError, match="wind file") as info:
        wind_field(path)
    assert words in str(info.value)
    with pytest.raises(UserError, match="--wind-file"):
        check_wind("--wind-file", path)


def test_check_wind_names_a_missing_file_and_makes_a_found_one_absolute(tmp_path, monkeypatch):
    with pytest.raises(UserError, match="no wind file"):
        check_wind("--wind-file", str(tmp_path / "nope.toml"))
    _write(tmp_path, "[[uniform]]\nvelocity_ned_mps = [0, 0.3, 0]\n", "here.toml")
    monkeypatch.chdir(tmp_path)
    assert check_wind("--wind", "here.toml") == str(tmp_path / "here.toml")
    assert check_wind("--wind", "calm") == "calm"


def test_the_dashboard_draws_a_wind_files_fans_where_they_blow(tmp_path):
    from station.commands.winds import drawn_fans
    from station.params.arena import paper_arena

    arena = paper_arena()
    path = check_wind("--wind", _write(tmp_path, (
        'name = "two-fans"\n[[fan]]\nspeed_mps = 1.0\nposition_ned_m = [2.0, -2.0, -1.2]\n'
        'direction_ned = [0.0, 1.0]\nspread_rate = 0.2\n[[fan]]\nspeed_mps = 0.5\n'
        'site = "headwind"\n[[uniform]]\nvelocity_ned_mps = [0.1, 0.0, 0.0]\n'
    )))  # fmt: skip
    moved, head = drawn_fans(path, arena)
    assert moved.position_ned_m == (2.0, -2.0, -1.2) and moved.direction_ned == (0.0, 1.0)
    assert moved.spread_rate == 0.2 and moved.label == "two-fans #1"
    assert head.position_ned_m == arena.fans.headwind.position_ned_m
    assert head.direction_ned == arena.fans.headwind.direction and head.spread_rate == 0.11
    (cross,) = drawn_fans("crosswind-0.5", arena)
    assert cross.position_ned_m == arena.fans.crosswind.position_ned_m
    assert cross.label == "crosswind-0.5"
    assert drawn_fans("calm", arena) == () == drawn_fans("uniform:0.2,0,0", arena)


EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "winds"


def test_the_shipped_wind_files_blow_what_their_names_say():
    # The track-holding and wrong-map tables fly these files (docs/experiments.md, Track
    # holding); a table's row (and the seeds of its trials) is the file's name.
    files = sorted(EXAMPLES.glob("*.toml"))
    assert len(files) == 10
    for path in files:
        wind = load_wind_file(path)
        assert wind.name == path.stem
        field = wind_field(str(path), 0)
        if path.stem.startswith("uniform-0.7-to-"):
            heading = np.radians(float(path.stem.rsplit("-", 1)[1]))
            expected = 0.7 * np.array([np.cos(heading), np.sin(heading), 0.0])
            for p in POINTS:
                np.testing.assert_allclose(field.wind_at(p, 2.0), expected, atol=1e-6)
        else:  # the arena's crosswind fan moved along x, blowing towards +y
            x = float(path.stem.rsplit("x", 1)[1])
            (fan,) = wind.fan
            assert fan.position_ned_m == (x, -2.0, -1.5) and fan.direction_ned == (0.0, 1.0)
            assert fan.speed_mps == 1.0
