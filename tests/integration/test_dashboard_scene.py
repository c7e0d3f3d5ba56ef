"""The 3D scene on a real viser server, and the snapshot a real station flying the emulator fills
for the dashboard (plan, timer, the command in force, the plot rows, the events)."""

from __future__ import annotations

import contextlib
import math
from collections import deque
from dataclasses import replace

import numpy as np
import pytest
import viser

from station.flight.safety import SafetyLimits
from station.params.arena import paper_arena
from station.params.vehicle import load_vehicle
from station.runtime.flight_state import Intent, IntentKind
from station.runtime.pose_sources import TRAIL_POINTS
from station.runtime.snapshot import StationSnapshot
from tests.integration.station_fixtures import live_station, wait_for
from ui.scene import ESTIMATE, TRAIL_EVERY, TRUTH, ArenaScene


@contextlib.contextmanager
def _scene(wind: str = "crosswind-1.0"):
    with contextlib.redirect_stdout(None):
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        yield ArenaScene(server, wind, paper_arena(), load_vehicle("rgblimp-q"))
    finally:
        server.stop()


def test_the_trail_keeps_moving_once_its_buffer_is_full():
    trail: deque = deque(maxlen=TRAIL_POINTS)
    count = 0
    with _scene() as scene:
        for i in range(TRAIL_POINTS + 100):
            trail.append((0.01 * i, 0.0, -1.5))
            count += 1
            scene.update(
                StationSnapshot(
                    pose_ned=(0.01 * i, 0.0, -1.5, 0.0, 0.0, 0.0), trail_ned_m=tuple(trail),
                    trail_count=count,
                )
            )  # fmt: skip
            if i == TRAIL_POINTS + 10:
                at_full = np.array(scene.trail.points)
        newest = np.array(scene.trail.points)
    assert len(newest) == TRAIL_POINTS - 1  # segments: scrolled, not grown without bound
    assert newest[-1, 1, 0] >= 0.01 * (TRAIL_POINTS + 99 - TRAIL_EVERY)  # redrawn at 1 in 3
    assert newest[-1, 1, 0] > at_full[-1, 1, 0] + 0.5


def test_nothing_of_the_vehicle_before_the_first_pose_then_plan_and_wind_map():
    with _scene() as scene:
        truth_only = StationSnapshot(truth_p_ned_m=(0.0, 0.0, -1.5), wind_true_ned_mps=(0, 0, 0))
        scene.update(truth_only)
        assert not scene.blimp.visible and not scene.truth.visible and not scene.plan.visible
        plan = tuple((1.0 + 0.05 * i, 0.0, -1.5) for i in range(21))
        flying = replace(
            truth_only, state="FLYING", flight_t_s=1.0, pose_ned=(1.0, 0.0, -1.5, 0.0, 0.0, 0.0),
            plan_ned_m=plan, wind_hat_ned_mps=(0.0, 0.8, 0.0), wind_true_ned_mps=(0.0, 1.0, 0.0),
            applied=(10.0, 20.0, -10.0),
        )  # fmt: skip
        for i in range(5):  # 0.4 m apart: a wind sample each
            scene.update(replace(flying, pose_ned=(1.0 + 0.4 * i, 0.0, -1.5, 0.0, 0.0, 0.0)))
        assert scene.blimp.visible and scene.plan.visible and scene.plan_end.visible
        assert np.allclose(scene.plan_end.position, (2.0, 0.0, 1.5))
        assert scene.wind_samples == 5 and scene.wind_hat.visible and scene.wind_true.visible
        arrows = np.array(scene.wind_hat.points)
        assert arrows.shape == (5, 2, 3)
        assert np.allclose(arrows[0, 1] - arrows[0, 0], (0.0, -0.4, 0.0))  # 0.5 m per m/s, z-up
        scene.update(replace(flying, plan_ned_m=()))
        assert not scene.plan.visible
        scene.update(replace(flying, flight_t_s=0.1))  # another flight: a new wind map
        assert not scene.wind_hat.visible or len(scene.wind_hat.points) == 1


def test_the_snapshot_in_flight_and_after_an_abort():
    limits = SafetyLimits(mocap_timeout_s=3.0, link_timeout_s=3.0)
    with live_station(controller="mhe-mpc", limits=limits) as (runtime, _vehicle):
        wait_for(runtime, lambda s: s.state == "READY", 15, "READY")
        runtime.submit(Intent(IntentKind.ARM))
        wait_for(runtime, lambda s: s.state == "ARMED", 15, "ARMED")
        runtime.submit(Intent(IntentKind.RELEASE))
        flying = wait_for(runtime, lambda s: s.phase == "control" and s.plan_ned_m, 15, "plan")
        assert flying.command_in_force and flying.flight_t_s > 0 and not flying.flight_over
        assert flying.battery_v and flying.telemetry_age_s < 1 and flying.mocap_age_s < 1
        assert flying.lateral_limit_m == limits.lateral_limit_m
        start = np.array(flying.plan_ned_m[0])
        assert np.linalg.norm(start - np.array(flying.pose_ned[:3])) < 0.3
        assert flying.plan_ned_m[-1][0] > flying.plan_ned_m[0][0]  # ahead along the arena
        rows = flying.recent_ticks
        assert len(rows) >= 20 and all(b.t_s > a.t_s for a, b in zip(rows, rows[1:], strict=False))
        assert all(math.isfinite(r.thrust_cmd_gf) and math.isfinite(r.solve_ms) for r in rows[-5:])
        runtime.submit(Intent(IntentKind.ABORT))
        aborted = wait_for(runtime, lambda s: s.state == "ABORTED", 10, "ABORTED")
        later = wait_for(runtime, lambda s: s.t_s > aborted.t_s + 1.2, 5, "time")  # rows: 1 s
    assert later.flight_over and later.flight_t_s == aborted.flight_t_s
    assert not later.command_in_force and later.command is not None
    assert later.plan_ned_m == ()
    assert all(math.isnan(r.thrust_cmd_gf) for r in later.recent_ticks)
    assert any("FLYING -> ABORTED" in e for e in later.events)
    assert later.trail_count > TRAIL_POINTS or later.trail_count == len(later.trail_ned_m)


def test_the_fans_follow_the_snapshot_a_wind_files_and_another_flights():
    from station.runtime.snapshot import DrawnFan
    from ui.scene import zup_from_ned

    moved = DrawnFan((2.0, -2.0, -1.2), (0.0, 1.0), "two-fans #1", spread_rate=0.2)
    head = DrawnFan((6.0, 0.0, -1.5), (-1.0, 0.0), "two-fans #2")
    with _scene("crosswind-1.0") as scene:
        (named,) = scene.fans  # the dashboard's wind until a snapshot says otherwise
        assert named.position_ned_m == paper_arena().fans.crosswind.position_ned_m
        scene.update(StationSnapshot())  # fans None: a station that does not know its wind
        assert scene.fans == (named,)
        scene.update(StationSnapshot(fans=(moved, head)))  # a wind file's two fans
        assert scene.fans == (moved, head) and len(scene._fan_nodes) == 4
        boxes = [n for n in scene._fan_nodes if n.name.endswith(("fan0", "fan1"))]
        assert np.allclose(boxes[0].position, zup_from_ned(moved.position_ned_m))
        assert np.allclose(boxes[1].position, zup_from_ned(head.position_ned_m))
        jet = np.array(next(n for n in scene._fan_nodes if n.name.endswith("fan0_jet")).points)
        widest = np.abs(jet[:, :, 1] - 2.0).max()  # the jet blows along +y from y = -2
        assert widest == pytest.approx(4.0)
        scene.update(StationSnapshot(fans=()))  # fly again, calm
        assert scene.fans == () and scene._fan_nodes == []


def test_a_loaded_wind_map_is_drawn_as_its_own_arrows():
    from station.estimation.wind_map import WindMap

    wind_map = WindMap.empty()
    x = np.linspace(0.5, 5.5, 300)
    path = np.stack([x, np.zeros_like(x), np.full_like(x, -1.5)], axis=1)
    wind_map.add_samples(path, np.tile([0.0, 0.8, 0.0], (len(x), 1)))  # NED: towards +y, east
    with contextlib.redirect_stdout(None):
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        scene = ArenaScene(server, "crosswind-1.0", paper_arena(), None, wind_map)
        arrows = np.array(scene.wind_map_arrows.points)
        plain = ArenaScene(server, "calm", paper_arena())
    finally:
        server.stop()
    assert len(arrows) >= 10  # every 0.4 m along the 5 m flown
    assert np.all((arrows[:, 0, 0] > 0.2) & (arrows[:, 0, 0] < 5.8))
    assert np.allclose(arrows[:, 0, 2], 1.5, atol=0.25)  # drawn at the height flown (z up)
    shaft = arrows[:, 1] - arrows[:, 0]
    assert np.allclose(shaft[:, 1], -0.4, atol=0.05) and np.allclose(shaft[:, 2], 0.0)
    assert tuple(np.asarray(scene.wind_map_arrows.colors).tolist()) not in {ESTIMATE, TRUTH}
    assert plain.wind_map_arrows is None


def test_the_dashboard_draws_the_map_its_station_flies_with():
    from types import SimpleNamespace

    from station.estimation.wind_map import WindMap
    from ui.dashboard import Dashboard

    wind_map = WindMap.empty()
    x = np.linspace(0.5, 5.5, 300)
    wind_map.add_samples(
        np.stack([x, np.zeros_like(x), np.full_like(x, -1.5)], axis=1),
        np.tile([0.0, 0.8, 0.0], (len(x), 1)),
    )
    station = SimpleNamespace(params=None, config=SimpleNamespace(limits=None, wind_map=wind_map))
    dashboard = Dashboard(station, port=0, wind="crosswind-1.0")  # type: ignore[arg-type]
    with contextlib.redirect_stdout(None):
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        dashboard._build_views(server)
        drawn = dashboard.scene.wind_map_arrows
        assert drawn is not None and len(np.array(drawn.points)) >= 10
        station.config.wind_map = None
        dashboard._build_views(server)
        assert dashboard.scene.wind_map_arrows is None
    finally:
        server.stop()
