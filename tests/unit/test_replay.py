"""The replay's snapshots rebuilt from a flight log (station/runtime/replay.py), and its clock.

The logs are written by the station's own FlightLog on a fake clock, records made up with known
values (a pose whose x is its time), so every figure a snapshot shows can be checked against the
record it must come from.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from station.common.errors import UserError
from station.runtime.flight_log import FlightLog, read_log
from station.runtime.flight_state import Intent, IntentKind
from station.runtime.replay import REFILL_S, LogReplay, ReplayClock, load_recording
from ui.plots import PlotHistory

MOCAP_HZ = 60.0
FIRST_POSE_S = 0.3
RELEASE_S = 1.0
END_S = 4.0


def _pose(t: float) -> list[float]:
    """A pose that names its time: x = t, y = 0.1 sin t, 1.5 m up, ψ = 0.01 t."""
    return [t, 0.1 * math.sin(t), -1.5, 0.0, 0.0, 0.01 * t]


def _mocap(t: float, frame: int) -> dict:
    return {"t_s": t, "frame_number": frame, "position_zup_m": [0, 0, 0],
            "quaternion_xyzw": [0, 0, 0, 1], "pose_ned": _pose(t)}  # fmt: skip


class _Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t

    def ns(self) -> int:
        return round(1e15 + self.t * 1e9)


def _write_log(path, *, transitions: bool = True) -> list[float]:
    """A 4 s station log: poses from 0.3 s at 60 Hz, states by /events, commands from the
    release at 1 s to the end at 4 s. Returns the pose times."""
    clock = _Clock()
    log = FlightLog(path, clock_ns=clock.ns)
    events = (
        [(0.05, "DISCONNECTED -> CONNECTED"), (0.5, "CONNECTED -> READY"),
         (0.8, "READY -> ARMED"), (RELEASE_S, "ARMED -> FLYING"),
         (END_S, "FLYING -> ENDED: arena end")]
        if transitions else [(RELEASE_S, "released"), (END_S, "flight over: arena end")]
    )  # fmt: skip
    times = []
    steps = sorted(
        [("/mocap", FIRST_POSE_S + k / MOCAP_HZ) for k in range(int((END_S - 0.3) * MOCAP_HZ))]
        + [("/command", RELEASE_S + k * 0.025) for k in range(int((END_S - RELEASE_S) / 0.025))]
        + [("/events", t) for t, _ in events],
        key=lambda s: s[1],
    )
    texts = dict((t, text) for t, text in events)
    for topic, t in steps:
        clock.t = t
        if topic == "/mocap":
            times.append(t)
            log.write(topic, _mocap(t, len(times)))
        elif topic == "/command":
            command = {"thrust_gf": 10.0 + t, "delta_x_mm": 1.0, "delta_y_mm": -1.0}
            log.write(topic, {"t_s": t, "phase": "control", "t_flight_s": t - RELEASE_S, **command})
        else:
            log.write(topic, {"t_s": t, "text": texts[t]})
    log.close()
    return times


@pytest.fixture(scope="module")
def station_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("replay") / "flight.mcap"
    _write_log(path)
    # The times and poses as logged (the log rounds them: microseconds, nine digits).
    logged = read_log(path)["/mocap"]
    return LogReplay(load_recording(path)), np.array([r["t_s"] for r in logged]), logged


def test_a_seek_shows_the_last_pose_recorded_at_or_before_that_time(station_log):
    replay, times, logged = station_log
    rng = np.random.default_rng(1)
    for t in [*rng.uniform(FIRST_POSE_S, END_S, 40), times[10], times[-1]]:
        replay.seek(t)
        snap = replay.snapshot()
        recorded = logged[int(np.flatnonzero(times <= t)[-1])]["pose_ned"]
        assert snap.t_s == pytest.approx(t)
        assert snap.pose_ned == tuple(recorded), t
        assert snap.pose_ned == pytest.approx(_pose(t), abs=1.1 / MOCAP_HZ)  # within a frame of t
        assert snap.trail_ned_m[-1] == tuple(recorded[:3])
        assert snap.trail_count == int(np.sum(times <= t))
    replay.seek(0.1)
    before = replay.snapshot()
    assert before.pose_ned is None and before.trail_count == 0 and before.trail_ned_m == ()


def test_the_state_flight_timer_and_command_follow_the_log(station_log):
    replay, *_ = station_log
    at = {t: replay.snapshot_at(t) for t in (0.3, 0.9, 2.5, END_S)}
    assert [at[t].state for t in at] == ["CONNECTED", "ARMED", "FLYING", "ENDED"]
    assert at[0.3].flight_t_s is None and at[0.9].command is None
    assert at[2.5].flight_t_s == pytest.approx(2.5 - RELEASE_S)
    assert not at[2.5].flight_over and at[END_S].flight_over
    assert at[END_S].end_reason == "arena end"
    assert at[2.5].command_in_force and not at[END_S].command_in_force
    assert at[2.5].command[0] == pytest.approx(10.0 + 2.5, abs=0.03)
    assert at[2.5].events[-1].endswith("ARMED -> FLYING")
    assert len(at[0.3].events) == 1


def test_the_plot_rows_fill_the_window_before_the_time_and_a_seek_back_refills_them(station_log):
    replay, times, logged = station_log
    rows = replay.snapshot_at(3.0).recent_ticks
    assert rows[-1].t_s <= 3.0 and rows[-1].t_s > 3.0 - 0.03
    assert rows[0].t_s == pytest.approx(replay.recording.start_s)  # the whole log: < REFILL_S
    for row in rows[::7]:
        recorded = np.flatnonzero(times <= row.t_s)
        if len(recorded):
            assert row.y_m == logged[int(recorded[-1])]["pose_ned"][1]
    history = PlotHistory()
    history.add(replay.snapshot_at(3.5).recent_ticks)
    history.add(replay.snapshot_at(1.2).recent_ticks)  # a seek back
    assert history.last_t_s <= 1.2 and history.last_t_s > 1.2 - 0.03
    assert len(history) == len(replay.snapshot_at(1.2).recent_ticks)


def test_the_rows_are_the_last_refill_window_of_a_long_log(tmp_path):
    clock = _Clock()
    log = FlightLog(tmp_path / "long.mcap", clock_ns=clock.ns)
    for k in range(int(40 * MOCAP_HZ)):
        clock.t = k / MOCAP_HZ
        log.write("/mocap", _mocap(clock.t, k))
    log.close()
    rows = LogReplay(load_recording(tmp_path / "long.mcap")).snapshot_at(30.0).recent_ticks
    assert rows[-1].t_s == pytest.approx(30.0, abs=0.03)
    assert rows[-1].t_s - rows[0].t_s == pytest.approx(REFILL_S, abs=0.05)


def test_pause_stops_the_clock_and_the_speed_scales_it():
    now = _Clock()
    clock = ReplayClock(0.0, 100.0, speed=2.0, clock=now)
    assert not clock.playing and clock.position() == 0.0
    clock.play()
    now.t = 3.0
    assert clock.position() == pytest.approx(6.0)
    clock.pause()
    now.t = 10.0
    assert clock.position() == pytest.approx(6.0) and not clock.playing
    clock.set_speed(0.5)
    clock.play()
    now.t = 14.0
    assert clock.position() == pytest.approx(8.0)
    clock.seek(50.0)
    now.t = 16.0
    assert clock.position() == pytest.approx(51.0)
    now.t = 1000.0
    assert clock.position() == 100.0 and not clock.playing  # stops at the end
    clock.play()  # and plays again from the start
    assert clock.position() == 0.0 and clock.playing
    with pytest.raises(UserError, match="--speed"):
        clock.set_speed(0.0)


def test_a_replay_commands_nothing(station_log):
    replay, *_ = station_log
    before = replay.snapshot_at(2.0)
    replay.submit(Intent(IntentKind.ABORT))
    assert replay.refused["abort"] == 1
    assert replay.snapshot_at(2.0).state == before.state == "FLYING"


def test_a_lockstep_log_flies_from_its_release_to_its_last_event(tmp_path):
    _write_log(tmp_path / "lockstep.mcap", transitions=False)
    replay = LogReplay(load_recording(tmp_path / "lockstep.mcap"))
    states = [replay.snapshot_at(t).state for t in (0.5, 2.0, END_S)]
    assert states == ["ARMED", "FLYING", "ENDED"]
    assert replay.snapshot_at(END_S).end_reason == "arena end"


def test_files_that_are_no_flight_log_are_refused_in_words(tmp_path):
    with pytest.raises(UserError, match="no such flight log"):
        load_recording(tmp_path / "missing.mcap")
    text = tmp_path / "notes.mcap"
    text.write_text("hi\n")  # shorter than an MCAP header
    with pytest.raises(UserError, match="not an MCAP flight log"):
        load_recording(text)
    clock = _Clock()
    log = FlightLog(tmp_path / "events.mcap", clock_ns=clock.ns)
    log.write("/events", {"t_s": 0.0, "text": "DISCONNECTED -> CONNECTED"})
    log.close()
    with pytest.raises(UserError, match="no mocap pose in this log"):
        load_recording(tmp_path / "events.mcap")
    cut = tmp_path / "cut.mcap"
    _write_log(cut)
    cut.write_bytes(cut.read_bytes()[:200])  # the header and no chunk
    with pytest.raises(UserError):
        load_recording(cut)


def test_the_fans_of_the_wind_named_are_in_every_snapshot(station_log):
    from station.runtime.snapshot import DrawnFan

    replay, *_ = station_log
    assert replay.snapshot_at(2.0).fans is None  # the log does not say its wind
    fan = DrawnFan((3.0, -2.0, -1.5), (0.0, 1.0), "crosswind-1.0")
    told = LogReplay(replay.recording, fans=(fan,))
    assert told.snapshot_at(0.0).fans == told.snapshot_at(END_S).fans == (fan,)
