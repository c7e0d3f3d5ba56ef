"""The flight core (station/flight/core.py): one tick's decision, the same for every shell."""

from __future__ import annotations

import math

import numpy as np
import pytest

from station.common.lifecycle import ControlOutput, SolveStats, StateEstimate
from station.flight.core import FlightCore, FlightRules, TickInput
from station.flight.counters import NAMES, station_counters
from station.flight.safety import SafetyLimits
from station.params.vehicle import arm_command_si, load_vehicle

PARAMS = load_vehicle("rgblimp-q")
DT = 0.025
TAKEOFF = arm_command_si(10.0, 0.0, 0.0)


class RecordingEstimator:
    """Returns the pose as the state; fails while `failing`; records what it was given."""

    def __init__(self) -> None:
        self.calls: list[tuple[np.ndarray, np.ndarray, float]] = []
        self.failing = False
        self.resets = 0

    def setup(self) -> None: ...

    def reset(self) -> None:
        self.resets += 1

    def step(self, pose: np.ndarray, u_applied: np.ndarray, t_s: float) -> StateEstimate:
        self.calls.append((np.array(pose), np.array(u_applied), t_s))
        x = np.zeros(12)
        x[:6] = np.nan_to_num(pose)
        return StateEstimate(x, np.zeros(3), SolveStats(success=not self.failing))


class ScriptedController:
    """Proposes `u` with `stats`, as set by the test."""

    def __init__(self) -> None:
        self.u: object = arm_command_si(8.0, 5.0, -5.0)
        self.stats = SolveStats()
        self.resets = 0

    def setup(self) -> None: ...

    def reset(self) -> None:
        self.resets += 1

    def step(self, estimate: StateEstimate, t_s: float) -> ControlOutput:
        return ControlOutput(np.asarray(self.u, dtype=float), self.stats)


def make_core(**rules: float | str) -> tuple[FlightCore, RecordingEstimator, ScriptedController]:
    est, ctl = RecordingEstimator(), ScriptedController()
    core = FlightCore(PARAMS, est, ctl, SafetyLimits(hold_ticks=2), FlightRules(**rules))
    return core, est, ctl


def tick(k: int, *, released: bool = True, y: float = 0.0, altitude: float = 1.5,
         x: float | None = None, new: bool = True, pose_age: float = 0.01, link_age: float = 0.0,
         reported: np.ndarray | None = None) -> TickInput:  # fmt: skip
    pose = np.array([k * DT if x is None else x, y, -altitude, 0.0, 0.0, 0.0])
    return TickInput(
        released=released, clock_s=k * DT, t_s=max(0.0, k * DT), pose_ned=pose,
        pose_is_new=new, pose_age_s=pose_age, link_age_s=link_age,
        reported_si=TAKEOFF if reported is None else reported,
    )  # fmt: skip


def fly_to(core: FlightCore, k_end: int, **kw: object) -> list:
    core.release()
    return [core.step(tick(k, **kw)) for k in range(k_end)]  # type: ignore[arg-type]


def test_armed_in_the_releaser_the_core_sends_the_take_off_thrust_and_estimates_nothing():
    core, est, _ = make_core()
    out = core.step(tick(0, released=False))
    assert out.phase == "armed" and np.allclose(out.u, TAKEOFF)
    assert out.estimate is None and not est.calls


def test_take_off_is_held_then_the_controller_commands_through_the_supervisor():
    core, est, ctl = make_core(takeoff_s=0.5)
    outs = fly_to(core, 30)
    takeoff, control = outs[:20], outs[20:]
    assert all(o.phase == "takeoff" and np.allclose(o.u, TAKEOFF) for o in takeoff)
    assert all(o.phase == "control" and o.controlled for o in control)
    assert np.allclose(control[0].u, ctl.u)
    assert len(est.calls) == 30, "the estimator runs on every tick from the release"
    assert est.resets == 1 and ctl.resets == 1, "release() starts a new flight"


def test_a_controlled_take_off_gives_the_controller_the_first_tick_after_the_release():
    for mode, first_controlled in (("hold", 40), ("controlled", 0)):
        core, est, ctl = make_core(takeoff_s=1.0, takeoff_mode=mode)
        assert core.step(tick(0, released=False)).phase == "armed"
        outs = fly_to(core, 50)
        phases = [o.phase for o in outs]
        assert phases == ["takeoff"] * first_controlled + ["control"] * (50 - first_controlled)
        assert np.allclose(outs[first_controlled].u, ctl.u)
        assert len(est.calls) == 50


def test_a_veto_of_the_first_controlled_command_holds_the_take_off_thrust():
    core, _, ctl = make_core(takeoff_mode="controlled")
    ctl.stats = SolveStats(status="cold start failed", success=False)
    out = fly_to(core, 1)[0]
    assert out.phase == "control" and out.veto and np.allclose(out.u, TAKEOFF)


def test_an_unknown_take_off_mode_is_refused_by_name():
    with pytest.raises(ValueError, match="takeoff_mode must be one of 'hold', 'controlled'"):
        FlightRules(takeoff_mode="steer")  # type: ignore[arg-type]


def test_a_tick_without_a_new_pose_gives_the_estimator_a_dropout():
    core, est, _ = make_core()
    core.release()
    core.step(tick(0))
    core.step(tick(1, new=False))
    assert np.isfinite(est.calls[0][0]).all() and np.isnan(est.calls[1][0]).all()


def test_the_estimator_is_told_what_the_lagging_actuators_produced():
    core, est, _ = make_core()
    core.release()
    core.step(tick(0, reported=np.zeros(3)))
    # The output reported now is the setpoint the device took after the last tick: it acted over
    # the interval since, and the propeller lags it (first order, the vehicle's time constant).
    core.step(tick(1, reported=TAKEOFF))
    core.step(tick(2, reported=TAKEOFF))
    u0, u1, u2 = (c[1] for c in est.calls)
    assert np.allclose(u0, 0.0)
    tau, f = PARAMS.actuators.thrust_time_constant_s, TAKEOFF[0]
    gain = tau / DT * (1 - math.exp(-DT / tau))
    assert u1[0] == pytest.approx(f * (1 - gain), rel=1e-9) and u1[0] < 0.15 * f
    after_first = f * (1 - math.exp(-DT / tau))
    assert u2[0] == pytest.approx(f - (f - after_first) * gain, rel=1e-9)
    assert np.allclose(u2[1:], 0.0)


@pytest.mark.parametrize(
    ("kw", "phase", "code"),
    [
        ({"y": 2.0}, "aborted", "lateral-limit"),
        ({"altitude": 3.6}, "aborted", "altitude"),
        ({"pose_age": 0.6}, "aborted", "mocap-lost"),
        ({"link_age": 1.2}, "aborted", "link-lost"),
        ({"x": 6.0}, "ended", "arena-end"),
        ({"altitude": 0.04}, "ended", "floor"),
    ],
)
def test_end_and_abort_rules_latch_until_the_next_release(kw, phase, code):
    core, _, _ = make_core()
    core.release()
    first = core.step(tick(5, **kw))
    assert first.phase == phase and first.code == code and first.u is None
    later = core.step(tick(6))
    assert later.phase == phase and later.u is None, "latched"
    assert core.counters["aborts"] == (phase == "aborted")
    core.release()
    assert core.step(tick(7)).phase == "takeoff"


def test_an_abort_while_armed_latches_too():
    core, _, _ = make_core()
    out = core.step(tick(0, released=False, pose_age=math.inf))
    assert out.phase == "aborted" and out.code == "mocap-lost" and "never" in out.abort


def test_the_time_limit_ends_the_flight():
    core, _, _ = make_core(max_flight_s=0.5)
    outs = fly_to(core, 25)
    assert outs[19].phase == "takeoff" and outs[20].phase == "ended"
    assert outs[20].end == "time-limit"


def test_a_failed_solve_is_vetoed_held_then_neutral_and_counted():
    core, _, ctl = make_core(takeoff_s=0.0)
    core.release()
    good = core.step(tick(0)).u
    ctl.stats = SolveStats(status="infeasible", success=False)
    outs = [core.step(tick(k)) for k in (1, 2, 3)]
    assert all(o.veto.startswith("solver failed") for o in outs)
    assert np.allclose(outs[0].u, good) and np.allclose(outs[1].u, good)
    assert np.allclose(outs[2].u, core.safety.neutral)
    assert core.counters["controller failures"] == 3
    report = station_counters(core, {"ticks": 4})
    assert report["vetoes"] == {"solver failed": 3} and list(report) == list(NAMES)


def test_commands_beyond_the_limits_are_clamped_and_counted():
    core, _, ctl = make_core(takeoff_s=0.0)
    ctl.u = [1.0, 0.2, -0.2]  # 102 gf, 200 mm, -200 mm
    outs = fly_to(core, 2)
    lower, upper = PARAMS.input_bounds_si()
    assert np.allclose(outs[1].u, [upper[0], upper[1], lower[2]])
    assert core.safety.clamps == 2


def test_an_estimator_failing_eight_ticks_in_a_row_is_restarted():
    core, est, _ = make_core()
    core.release()
    est.failing = True
    outs = [core.step(tick(k)) for k in range(8)]
    assert core.counters["estimator resets"] == 1 and est.resets == 2
    assert outs[-1].events == ("estimator reset after 8 failed steps",)
    assert core.counters["estimator failures"] == 8


def test_the_report_refuses_a_name_it_does_not_define():
    core, _, _ = make_core()
    with pytest.raises(ValueError, match="not a station counter"):
        station_counters(core, {"frames": 3})


def test_a_short_mocap_gap_is_ridden_through_a_longer_one_holds_then_aborts():
    core, _est, ctl = make_core(takeoff_s=0.0)
    core.release()
    first = core.step(tick(0))
    assert first.phase == "control" and np.allclose(first.u, ctl.u)
    ctl.u = arm_command_si(12.0, -10.0, 10.0)  # what the controller wants during the gap
    ridden = core.step(tick(1, new=False, pose_age=0.05))
    assert np.allclose(ridden.u, ctl.u) and not ridden.veto, "50 ms: the estimate flies on"
    held = core.step(tick(2, new=False, pose_age=0.2))
    assert np.allclose(held.u, ctl.u), "the last command sent is held"
    ctl.u = arm_command_si(4.0, 30.0, 30.0)
    held = core.step(tick(3, new=False, pose_age=0.3))
    assert np.allclose(held.u, arm_command_si(12.0, -10.0, 10.0))
    assert "mocap gap (0.30 s without a pose): holding the previous command" in held.veto
    assert core.safety.vetoes["mocap gap"] == 2
    back = core.step(tick(4, pose_age=0.01))
    assert np.allclose(back.u, ctl.u) and not back.veto, "the pose is back: control again"
    aborted = core.step(tick(5, new=False, pose_age=0.5))
    assert aborted.phase == "aborted" and aborted.code == "mocap-lost"
