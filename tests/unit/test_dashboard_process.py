"""The station's side of the dashboard's process (ui/dashboard_process.py) without the process:
what it does with the child's messages, and the options it takes."""

from __future__ import annotations

import pytest

from station.runtime.flight_state import Intent, IntentKind
from station.runtime.snapshot import RECENT_TICKS, StationSnapshot, tick_row
from ui.controls import Simulation
from ui.dashboard_process import DashboardProcess


class _Station:
    params = "the vehicle"

    def __init__(self) -> None:
        self.submitted: list[Intent] = []

    def submit(self, intent: Intent) -> None:
        self.submitted.append(intent)

    def snapshot(self) -> StationSnapshot:
        return StationSnapshot()


def test_the_child_s_intents_reach_the_station_and_fly_again_the_simulation():
    station, asked = _Station(), []
    board = DashboardProcess(station, simulation=Simulation(("calm",), "calm", asked.append))
    assert board._handle(("intent", Intent(IntentKind.ABORT))) is True
    assert station.submitted == [Intent(IntentKind.ABORT)] and board.intents == 1
    assert board._handle(("fly-again", "crosswind-0.5")) is True and asked == ["crosswind-0.5"]
    figures = {"updates": 7, "cpu_s": 0.5, "threads_cpu_s": {"dashboard-update": 0.5}}
    assert board._handle(("report", figures)) is False
    assert board.updates == 7 and board.cpu_s == 0.5 and board.update_errors == 0
    assert board.report.threads_cpu_s == {"dashboard-update": 0.5}


def test_what_the_child_is_given_of_the_station_and_what_is_refused():
    board = DashboardProcess(_Station(), port=0, wind="calm",
                             simulation=Simulation(("calm",), "calm", print))  # fmt: skip
    settings = board._settings
    assert settings["params"] == "the vehicle" and settings["limits"] is None
    assert settings["simulation"] == (("calm",), "calm"), "no callable crosses the socket"
    assert settings["port"] == 0 and settings["wind"] == "calm"
    with pytest.raises(TypeError, match="replay"):
        DashboardProcess(_Station(), replay=object())
    with pytest.raises(AttributeError):
        _ = board.not_a_figure


ROWS = [tick_row(0.025 * k, late_ms=0.1 * k) for k in range(1000)]
"""The station's tick rows, each made once and then shared by the snapshots, as the loop does."""


def _snap(tick: int, trail_count: int) -> StationSnapshot:
    rows = tuple(ROWS[tick - RECENT_TICKS + 1 : tick + 1])
    trail = tuple((0.01 * k, 0.0, -1.5) for k in range(trail_count - 5, trail_count))
    return StationSnapshot(
        t_s=rows[-1].t_s, recent_ticks=rows, trail_ned_m=trail, trail_count=trail_count
    )


def test_a_thinned_snapshot_is_made_whole_again_by_the_child():
    from ui.dashboard_process import TRAIL_EVERY, RemoteStation, thin

    first = _snap(400, 600)
    child = RemoteStation(lambda _m: None, {"params": None, "limits": None, "wind_map": None},
                          first)  # fmt: skip
    sent, last, trails = 0, first, 0
    for k in range(1, 2 * TRAIL_EVERY + 1):
        snap = _snap(400 + 3 * k, 600 + 4 * k)  # 3 ticks and 4 poses later
        sent += 1
        message = thin(snap, last, sent)
        assert len(message[0].recent_ticks) == 3 and message[1] is False
        child.receive(*message)
        got = child.snapshot()
        assert got.recent_ticks == snap.recent_ticks and got.t_s == snap.t_s
        trails += message[2]
        if message[2]:  # the trail sent: the child's is the station's
            assert got.trail_ned_m == snap.trail_ned_m and got.trail_count == snap.trail_count
        else:  # kept, with its own count, so the scene redraws only a trail it has
            assert got.trail_ned_m != snap.trail_ned_m and got.trail_count < snap.trail_count
        last = snap
    assert trails == 2, "the trail goes with one snapshot in TRAIL_EVERY"
    restarted = _snap(50, 5)  # a new station (fly --manual's Fly again): all of it again
    message = thin(restarted, last, sent + 1)
    assert message[1:] == (True, True) and message[0] is restarted
    child.receive(*message)
    assert child.snapshot() == restarted
