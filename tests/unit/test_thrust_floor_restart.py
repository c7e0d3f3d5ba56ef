"""The track MPC's restart from its thrust floor (`MpcSettings.thrust_floor_restart`, fast back
end): the plan has a slow local minimum (thrust at its floor, the lateral mass at its end) that
a warm start does not leave while the vehicle sinks; a restart at full thrust does."""

from __future__ import annotations

import numpy as np
import pytest

from station.experiments import campaign, track_bench
from station.experiments.campaign import plan
from station.experiments.oracle_map import OracleWindMap
from station.params.vehicle import GF_TO_N, load_vehicle
from station.problems import ocp
from station.problems.backends.fast import FastMpc

# Campaign trial 1 of seed 0 in a steady 0.3 m/s wind towards 330°, `mhe-mpc-map` without the
# restart, 2 s after a controlled take-off: 1.16 m up (released at 1.5 m), 0.20 m off the line,
# 0.59 m/s against the 1.22 m/s asked for, the thrust at its 1 gf floor and δy at −45 mm.
SINKING = np.array(
    [1.0675, -0.2032, -1.1552, -0.2026, 0.0039, 0.1912, 0.5902, -0.242, 0.1829, 0.0364, 0.051,
     0.059]
)  # fmt: skip
WIND = np.array([0.2229, -0.153, 0.0252])
AT_THE_FLOOR = np.array([1.0 * GF_TO_N, 0.0184, -0.045])


@pytest.fixture(scope="module")
def params():
    return load_vehicle("rgblimp-q")


def _solve_twice(params, x0, wind, u_prev, restart: bool):
    backend = FastMpc(params, ocp.track_mpc_settings(thrust_floor_restart=restart))
    first = backend.solve(x0, wind, u_prev)
    second = backend.solve(x0, wind, first.u[0])
    return backend, first, second


def test_the_preset_restarts_and_the_paper_form_does_not():
    assert ocp.track_mpc_settings().thrust_floor_restart
    assert not ocp.MpcSettings().thrust_floor_restart
    assert not ocp.lqr_mpc_settings().thrust_floor_restart


def test_a_plan_stuck_at_the_thrust_floor_restarts_at_full_thrust(params):
    backend, first, second = _solve_twice(params, SINKING, WIND, AT_THE_FLOOR, restart=False)
    assert first.success and second.success
    # Without the restart the plan stays in the slow minimum, tick after tick.
    for sol in (first, second):
        assert np.allclose(sol.u[:5, 0], AT_THE_FLOOR[0])
    assert first.u[0, 2] == pytest.approx(-0.045)

    backend, first, second = _solve_twice(params, SINKING, WIND, AT_THE_FLOOR, restart=True)
    assert first.success and first.status == "ok (restarted at full thrust)"
    assert first.u[0, 0] > 10.0 * GF_TO_N and first.u[0, 2] > -0.03
    # Flying, it is not at the floor again: the next tick is a plain warm start.
    assert second.status == "ok" and second.u[0, 0] > 10.0 * GF_TO_N
    assert backend.restart_checks == 1 and backend.restarts == 1


@pytest.mark.parametrize(
    ("altitude_m", "speed_mps", "checked"),
    [
        (1.5, 1.45, 0),  # faster than the 1 m/s asked for: the floor is not even questioned
        (2.5, 0.9, 2),  # slower, but 1 m too high: full thrust costs more, both ticks keep it
    ],
)
def test_where_the_floor_is_right_the_plan_stays_there(params, altitude_m, speed_mps, checked):
    """In calm air, at the floor: the solve is the one without the restart, to the last bit."""
    x0 = np.zeros(12)
    x0[2], x0[6] = -altitude_m, speed_mps
    u_prev = np.array([AT_THE_FLOOR[0], 0.0, 0.0])
    _, without, _ = _solve_twice(params, x0, np.zeros(3), u_prev, restart=False)
    backend, with_restart, _ = _solve_twice(params, x0, np.zeros(3), u_prev, restart=True)
    assert backend.restart_checks == checked and backend.restarts == 0
    assert with_restart.status == "ok"
    assert np.array_equal(with_restart.u, without.u)
    assert with_restart.u[0, 0] == pytest.approx(AT_THE_FLOOR[0])


def test_the_tailwind_trial_that_sank_now_holds_the_line(tmp_path, monkeypatch):
    """The flight of `SINKING`: without the restart it sinks to 0.6 m and ends 0.26 m off (over
    the 0.2 m target); with it, it ends on the line at the release altitude."""
    winds = track_bench.uniform_winds(0.3, 30.0, tmp_path)
    wind = next(p for p in winds if p.endswith("-330.toml"))
    arena = track_bench.arena_with_takeoff("controlled")
    spec = plan(["mhe-mpc-map"], [wind], 2, 0, arena=arena)[1]
    fixed = track_bench.fly(spec)
    flown = campaign.fly_spec(spec, OracleWindMap.of(spec.wind))
    statuses = [s.status for s in flown.controller_stats if s is not None]
    assert 0 < statuses.count("ok (restarted at full thrust)") < 10
    monkeypatch.setitem(ocp.TRACK_PRESET, "thrust_floor_restart", False)
    monkeypatch.setattr(campaign, "_PAIRS", {})  # the campaign's pairs are built once
    stuck = track_bench.fly(spec)
    assert stuck["reached_end"] and abs(stuck["final_y_m"]) > 0.2
    assert fixed["reached_end"] and fixed["in_corridor"]
    assert abs(fixed["final_y_m"]) < 0.05
    assert fixed["final_altitude_m"] > stuck["final_altitude_m"] + 0.3
