"""`rgblimp validate-model` on small generated flight files: results, JSON shape, bad input."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from sim_device.actuators import IDEAL_ACTUATORS
from sim_device.plant import Plant
from station.cli import main
from station.experiments import validation
from station.params.vehicle import load_vehicle

HEADER = [*validation.STATE_COLUMNS, "rb_series_1", "rb_series_2", "rb_series_3"]
HEADER += ["Fl_series", "Fr_series", "alpha"]


def _generated_flight(thrusts_n=(0.03, 0.02), gondola_x_m=0.08, seconds=6.0):
    """A flight the plant itself flies, sampled at 60 Hz, as rows of HEADER."""
    params = load_vehicle("rgblimp")
    x0 = np.zeros(12)
    x0[2], x0[4], x0[6] = -1.5, 0.15, 0.5
    u = [*thrusts_n, gondola_x_m]
    plant = Plant(params, x0, u0=u, actuator_params=IDEAL_ACTUATORS, max_substep_s=1 / 60)
    states = [plant.state] + [plant.step(1 / 60) for _ in range(int(seconds * 60))]
    return [[*s, gondola_x_m, 0.0006, 0.238, u[0], u[1], 0.1] for s in states]


def _write(path, rows, header=HEADER):
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        writer.writerows(rows)
    return path


def _run(capsys, *argv):
    code = main(["validate-model", *map(str, argv)])
    out, err = capsys.readouterr()
    return code, out, err


def test_a_flight_the_plant_flew_validates_with_no_error(tmp_path, capsys):
    _write(tmp_path / "turning.csv", _generated_flight())
    _write(tmp_path / "straight.csv", _generated_flight(thrusts_n=(0.02, 0.02)))
    code, out, err = _run(capsys, tmp_path, "--vehicle", "rgblimp", "--json")
    assert code == 0, err
    report = json.loads(out)
    assert [f["file"] for f in report["flights"]] == ["straight.csv", "turning.csv"]
    turning = report["flights"][1]
    assert set(turning["data"]) == set(turning["sim"]) == set(validation.METRICS)
    for metric in validation.METRICS:
        assert turning["sim"][metric] == pytest.approx(turning["data"][metric], abs=1e-9)
    # The stronger left propeller yaws it right (positive ψ rate in NED).
    assert turning["data"]["turn_rate_dps"] > 5.0
    assert abs(report["flights"][0]["data"]["turn_rate_dps"]) < turning["data"]["turn_rate_dps"]
    assert turning["sample_interval_s"] == pytest.approx(1 / 60, rel=1e-3)
    summary = report["summary"]
    assert summary["n"] == 2 and summary["all_within"] == 2
    assert summary["within"] == {"speed": 2, "pitch": 2, "turn_rate": 2}


def test_a_different_vehicle_misses_and_the_table_marks_it(tmp_path, capsys):
    rows = _generated_flight()
    for row in rows:
        row[6] *= 1.5  # the data says it flew faster than it did
    _write(tmp_path / "fast.csv", rows)
    report = validation.validate_directory(load_vehicle("rgblimp"), tmp_path)
    assert not report["flights"][0]["within"]["speed"]
    assert report["summary"]["within"]["speed"] == 0
    code, out, _ = _run(capsys, tmp_path)
    assert code == 0
    assert "speed within 15 %:      0/1" in out and "*" in out.splitlines()[2]


def test_steady_state_is_the_last_half():
    states = np.zeros((120, 12))
    states[:, 6] = np.r_[np.full(60, 5.0), np.full(60, 1.0)]
    states[:, 4] = math.radians(3.0)
    states[:, 5] = np.r_[np.zeros(60), np.arange(60) / 60 * math.radians(10.0)]
    result = validation.steady_state(states)
    assert result["speed_mps"] == pytest.approx(1.0)
    assert result["pitch_deg"] == pytest.approx(3.0)
    assert result["turn_rate_dps"] == pytest.approx(10.0)


def _error(capsys, *argv):
    code, out, err = _run(capsys, *argv)
    assert code == 2 and out == ""
    assert "Traceback" not in err
    return err


def test_missing_and_empty_directories_are_user_errors(tmp_path, capsys):
    assert "no such directory" in _error(capsys, tmp_path / "nowhere")
    assert "no .csv files" in _error(capsys, tmp_path)
    _write(tmp_path / "a.csv", _generated_flight(seconds=1))
    assert "not a directory" in _error(capsys, tmp_path / "a.csv")


def _set_cell(line, column, text):
    """A mutation: the cell at file line `line` (header = 1) in `column` becomes `text`."""

    def mutate(header, rows):
        rows[line - 2][header.index(column)] = text
        return header, rows

    return mutate


def _drop_column(column):
    def mutate(header, rows):
        i = header.index(column)
        return header[:i] + header[i + 1 :], [row[:i] + row[i + 1 :] for row in rows]

    return mutate


def _shorten_line(line):
    def mutate(header, rows):
        rows[line - 2] = rows[line - 2][:-1]
        return header, rows

    return mutate


def _keep_lines(n):
    return lambda header, rows: (header, rows[:n])


@pytest.mark.parametrize(
    ("mutate", "expected"),
    [
        (_drop_column("e_1"), "line 1: missing column 'e_1'"),
        (_set_cell(7, "e_2", "abc"), "line 7, column 'e_2': expected a number, got 'abc'"),
        (_set_cell(4, "vb_2", "nan"), "line 4, column 'vb_2': expected a finite number, got 'nan'"),
        (_set_cell(9, "Fl_series", "inf"), "line 9, column 'Fl_series': expected a finite"),
        (_shorten_line(5), "line 5: expected 18 comma-separated values, got 17"),
        (_keep_lines(5), "5 data lines; expected at least 20"),
        (_set_cell(10, "e_2", "2.0"), "line 10, column 'e_2': pitch 2.0 rad; expected |θ| < π/2"),
    ],
)
def test_malformed_flight_files_name_file_line_and_column(tmp_path, capsys, mutate, expected):
    rows = [[repr(float(v)) for v in row] for row in _generated_flight(seconds=1)]
    header, rows = mutate(list(HEADER), rows)
    _write(tmp_path / "bad.csv", rows, header)
    err = _error(capsys, tmp_path)
    assert "bad.csv" in err and expected in err


def test_an_empty_file_and_an_unknown_vehicle_are_user_errors(tmp_path, capsys):
    (tmp_path / "empty.csv").write_text("")
    assert "empty.csv: empty file" in _error(capsys, tmp_path)
    assert "unknown vehicle 'nope'" in _error(capsys, tmp_path, "--vehicle", "nope")
    assert "'rgblimp-q' has no [gondola]" in _error(capsys, tmp_path, "--vehicle", "rgblimp-q")
