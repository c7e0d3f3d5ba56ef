"""The dashboard's plot history, chart data and instrument texts, without a browser."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from station.flight.safety import SafetyLimits
from station.params.arena import paper_arena
from station.params.vehicle import load_vehicle
from station.runtime.snapshot import StationSnapshot, TickRow, tick_row
from ui.instruments import (
    _COLOURS,
    LOST,
    NONE,
    OK,
    battery_line,
    collapse_repeats,
    command_html,
    device_line,
    events_html,
    flight_html,
    health_html,
)
from ui.plots import FIELDS, PlotHistory, chart_data, charts, loss_percent
from ui.scene import mass_position_frd_m

NAN = math.nan


def _row(t: float, **values: float) -> TickRow:
    base = dict.fromkeys(FIELDS, NAN)
    base.update(t_s=t, **values)
    return TickRow(**base)


def test_tick_row_takes_y_heading_altitude_from_the_pose_and_nan_for_what_is_missing():
    row = tick_row(2.0, pose_ned=(1.0, -0.4, -1.5, 0.0, 0.0, 0.3), command=(10.0, 1.0, -2.0))
    assert (row.y_m, row.psi_rad, row.altitude_m) == (-0.4, 0.3, 1.5)
    assert (row.thrust_cmd_gf, row.delta_x_cmd_mm, row.delta_y_cmd_mm) == (10.0, 1.0, -2.0)
    assert math.isnan(row.thrust_applied_gf) and math.isnan(row.wind_true_n_mps)
    assert math.isnan(row.rtt_ms)


def test_history_takes_each_tick_once_from_overlapping_snapshots_and_scrolls():
    history = PlotHistory(capacity=50)
    rows = [_row(0.025 * i, y_m=float(i)) for i in range(80)]
    for end in range(10, 81, 10):  # each snapshot repeats the last 40 ticks
        history.add(rows[max(0, end - 40) : end])
    cols = history.columns()
    assert len(cols) == 50
    assert list(cols[:, FIELDS.index("y_m")]) == [float(i) for i in range(30, 80)]


def test_window_bins_keep_the_last_value_and_the_largest_solver_time():
    history = PlotHistory()
    history.add([_row(0.025 * i, y_m=float(i), solve_ms=5.0 if i != 2 else 30.0) for i in range(8)])
    win = history.window(bin_s=0.1)
    assert list(win["y_m"]) == [3.0, 7.0]  # ticks 0-3 in the first bin, 4-7 in the second
    assert list(win["solve_ms"]) == [30.0, 5.0]


def test_history_restarts_when_the_station_time_goes_back():
    history = PlotHistory()
    history.add([_row(5.0), _row(5.1)])
    history.add([_row(0.1), _row(0.2)])
    assert list(history.columns()[:, 0]) == [0.1, 0.2]


def test_chart_data_starts_where_every_series_has_data_and_hides_the_empty_ones():
    thrust = next(c for c in charts(paper_arena()) if c.title == "Thrust F")
    t = np.arange(6) * 0.1
    win = {
        "t_s": t,
        "thrust_cmd_gf": np.array([NAN, NAN, 10.0, 11.0, NAN, NAN]),  # armed, then aborted
        "thrust_applied_gf": np.full(6, 2.0),
        "thrust_model_gf": np.full(6, NAN),
    }
    (x, cmd, device, model), shown = chart_data(thrust, win)
    assert shown == (True, True, False)
    assert list(x) == list(t[2:]) and cmd[0] == 10.0 and math.isnan(cmd[-1])
    assert np.all(np.isfinite(device))


def test_loss_percent_over_the_last_second():
    t = np.array([0.0, 0.5, 1.0, 1.5])
    received = np.array([0.0, 50.0, 100.0, 140.0])
    lost = np.array([0.0, 0.0, 0.0, 10.0])
    loss = loss_percent(received, lost, t)
    assert math.isnan(loss[0]) and loss[2] == 0.0
    assert loss[3] == 100.0 * 10 / (10 + 90)  # since t = 0.5: 90 received, 10 lost


def _snap(**kw) -> StationSnapshot:
    return replace(StationSnapshot(), **kw)


def test_a_silent_device_is_not_shown_as_what_it_last_said():
    limits = SafetyLimits()
    live = _snap(device_id=3, boot_id=9, device_state="ARMED", watchdog="OK", telemetry_age_s=0.02)
    assert "ARMED (watchdog OK)" in device_line(live, limits) and "OK" in device_line(live, limits)
    silent = replace(live, telemetry_age_s=2.5)
    line = device_line(silent, limits)
    assert "silent for 2.5 s" in line and "LOST" in line and "last reported ARMED" in line


def test_no_none_for_a_device_not_yet_identified():
    text = health_html(_snap(), SafetyLimits()) + flight_html(_snap()) + command_html(_snap())
    assert "None" not in text
    assert "no telemetry yet" in text and "last pose never" in text


def test_after_an_abort_the_last_command_is_not_shown_as_current():
    flying = _snap(state="FLYING", command=(12.0, 3.0, -4.0), command_in_force=True)
    assert "Command in force" in command_html(flying)
    aborted = replace(flying, state="ABORTED", command_in_force=False, command_age_s=1.5)
    text = command_html(aborted)
    assert "No command in force (ABORTED)" in text and "1.5 s ago" in text
    assert "Command in force" not in text


def test_flight_timer_and_distance_to_the_lateral_limit():
    s = _snap(flight_t_s=4.25, flight_over=True, pose_ned=(2.0, -1.7, -1.5, 0, 0, 0),
              lateral_limit_m=2.0)  # fmt: skip
    text = flight_html(s)
    assert "4.2 s" in text and "(over)" in text
    assert "0.30 m</b> to go" in text and "CLOSE" in text


def test_event_list_newest_first_repeats_collapsed_at_most_50_escaped():
    events = [f"{i:7.2f} s  event {i}" for i in range(70)]
    events += [f"{70 + i:7.2f} s  device refused a frame: <NOT_ARMED>" for i in range(5)]
    text = events_html(events)
    lines = text.split(">", 1)[1].rsplit("</pre", 1)[0].split("\n")
    assert lines[0].endswith("&lt;NOT_ARMED&gt; (×5)") and lines[0].startswith("  74.00 s")
    assert lines[1].endswith("event 69")
    assert len(lines) == 50 - 5 + 1
    assert collapse_repeats(["  1.00 s  a", "  2.00 s  b"]) == ["  1.00 s  a", "  2.00 s  b"]


def test_moving_mass_where_the_arm_puts_it():
    params = load_vehicle("rgblimp-q")
    arm = params.arm
    centre = mass_position_frd_m(params, 0.0, 0.0)
    assert np.allclose(centre, [0.0, 0.0, arm.base_depth_m + arm.backbone_length_m])
    forward = mass_position_frd_m(params, 30.0, 0.0)
    right = mass_position_frd_m(params, 0.0, -30.0)
    assert forward[0] > 0.02 and abs(forward[1]) < 1e-12 and forward[2] < centre[2]
    assert right[1] < -0.02 and abs(right[0]) < 1e-12


def test_the_battery_is_judged_against_the_vehicle_files_threshold():
    limits = SafetyLimits()
    low = battery_line(_snap(battery_v=3.30, telemetry_age_s=0.02), limits, 3.6)
    assert "LOW" in low and "3.30 V" in low and "below the 3.60 V a flight needs" in low
    assert _COLOURS[LOST] in low
    fine = battery_line(_snap(battery_v=3.95, telemetry_age_s=0.02), limits, 3.6)
    assert _COLOURS[OK] in fine and "LOW" not in fine and "3.95 V" in fine
    unknown = battery_line(_snap(battery_v=3.30, telemetry_age_s=0.02), limits, None)
    assert "LOW" not in unknown and _COLOURS[NONE] in unknown
    assert "not reported yet" in battery_line(_snap(), limits, 3.6)
