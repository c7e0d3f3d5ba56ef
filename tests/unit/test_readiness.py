"""Readiness of the vehicle itself (station/runtime/readiness.py) and in the state machine: a
fresh pose on the releaser, a plausible altitude, a charged battery; what the controls are told
is refused (FlightStateMachine.refusal, ui/controls.py's button_reasons)."""

from __future__ import annotations

import math

import pytest

from firmware_protocol.messages import DeviceState
from station.params.arena import load_arena
from station.params.vehicle import load_vehicle
from station.runtime.flight_state import FlightState, FlightStateMachine, Intent, IntentKind
from station.runtime.readiness import ReadinessRules, VehicleCheck, vehicle_reasons
from station.runtime.snapshot import StationSnapshot

RULES = ReadinessRules.of(load_arena("paper"), load_vehicle("rgblimp-q").battery)
ON = (0.01, -0.02, -1.49, 0.0, 0.05, math.radians(2.0))
GOOD = {"device heartbeat": 10.0, "telemetry": 50.0, "mocap": 60.0}


def _check(pose=ON, age_s=0.02, battery_v=4.1) -> VehicleCheck:
    return VehicleCheck(pose, age_s, battery_v)


def test_the_rules_come_from_the_arena_and_vehicle_files():
    assert RULES.release_p_ned_m == (0.0, 0.0, -1.5)
    assert RULES.tolerance_m == 0.15 and RULES.min_battery_v == 3.6
    assert math.isclose(math.degrees(RULES.heading_tolerance_rad), 15.0)
    assert RULES.altitude_range_m == (-0.1, 3.5)


def test_a_fresh_pose_on_the_releaser_with_a_charged_battery_is_ready():
    assert vehicle_reasons(_check(), RULES) == []


def test_no_pose_or_a_stale_one_is_not_ready():
    assert vehicle_reasons(_check(pose=None, age_s=math.inf), RULES) == [
        "no pose of the vehicle yet (mocap)"
    ]
    (reason,) = vehicle_reasons(_check(age_s=0.4), RULES)
    assert reason == "the pose is 0.40 s old (fresh: under 0.25 s)"


@pytest.mark.parametrize(
    ("pose", "expected"),
    [
        ((0.5, 0.0, -1.5, 0, 0, 0), "0.50 m from the release pose"),
        ((0.0, 0.2, -1.5, 0, 0, 0), "0.20 m from the release pose"),
        ((3.1, 0.4, -0.02, 0, 0, 0.3), "at x +3.10, y +0.40 m, 0.02 m up"),
        ((0.0, 0.0, -1.5, 0, 0, math.radians(30)), "heading +30 deg, 30 deg off"),
        ((0.0, 0.0, -1.5, 0, 0, 2 * math.pi - 0.4), "23 deg off the release heading"),
    ],
)
def test_off_the_releaser_is_not_ready_and_says_where(pose, expected):
    (reason,) = vehicle_reasons(_check(pose=pose), RULES)
    assert reason.startswith("not on the releaser") and expected in reason, reason


def test_just_inside_the_tolerances_is_ready():
    pose = (0.1, -0.1, -1.5, 0.0, 0.0, math.radians(-14.0))
    assert vehicle_reasons(_check(pose=pose), RULES) == []
    heading_wraps = (0.0, 0.0, -1.5, 0.0, 0.0, 2 * math.pi - math.radians(5.0))
    assert vehicle_reasons(_check(pose=heading_wraps), RULES) == []


def test_an_implausible_altitude_is_named():
    reasons = vehicle_reasons(_check(pose=(0.0, 0.0, -7.0, 0, 0, 0)), RULES)
    assert reasons[0].startswith("altitude 7.00 m is implausible (expected -0.1 to 3.5 m)")
    assert reasons[1].startswith("not on the releaser")


def test_a_low_or_unknown_battery_is_not_ready():
    (reason,) = vehicle_reasons(_check(battery_v=3.45), RULES)
    assert reason.startswith("battery 3.45 V, below the vehicle's 3.6 V")
    assert vehicle_reasons(_check(battery_v=3.6), RULES) == []
    assert vehicle_reasons(_check(battery_v=None), RULES) == [
        "no battery voltage from the device yet (telemetry)"
    ]
    assert vehicle_reasons(_check(battery_v=3.59), RULES)


def _connected() -> FlightStateMachine:
    m = FlightStateMachine(rules=RULES)
    m.on_identity(boot_id=3, t_s=0.0)
    m.on_device_state(DeviceState.DISARMED, 0.1)
    return m


def test_the_machine_is_ready_only_with_the_vehicle_on_the_releaser():
    m = _connected()
    m.on_rates(GOOD, 0.01, 1.0, vehicle=_check(pose=(0.6, 0.0, -1.5, 0, 0, 0)))
    assert m.state is FlightState.CONNECTED
    decision = m.apply_intent(Intent(IntentKind.ARM), 1.1)
    assert not decision.accepted and "not on the releaser" in decision.reason
    m.on_rates(GOOD, 0.01, 1.2, vehicle=_check())
    assert m.state is FlightState.READY
    m.on_rates(GOOD, 0.01, 1.3, vehicle=_check(battery_v=3.2))
    assert m.state is FlightState.CONNECTED and m.reasons[0].startswith("battery 3.20 V")


def test_after_an_abort_and_a_reset_mid_glide_the_station_is_not_ready_and_says_why():
    m = _connected()
    m.on_rates(GOOD, 0.01, 1.0, vehicle=_check())
    m.apply_intent(Intent(IntentKind.ARM), 1.1)
    m.on_device_state(DeviceState.ARMED, 1.2)
    m.apply_intent(Intent(IntentKind.RELEASE), 1.3)
    m.on_device_state(DeviceState.RELEASED, 1.4)
    gliding = _check(pose=(2.4, 0.3, -1.1, 0.0, 0.1, 0.2))
    m.on_rates(GOOD, 0.01, 2.0, vehicle=gliding)
    assert m.state is FlightState.FLYING and m.reasons == [], "a flight is off the releaser"
    m.apply_intent(Intent(IntentKind.ABORT), 2.1)
    m.on_device_state(DeviceState.ABORTED, 2.2)
    assert m.apply_intent(Intent(IntentKind.RESET_ABORT), 2.3).accepted
    m.on_device_state(DeviceState.DISARMED, 2.4)
    m.on_rates(GOOD, 0.01, 2.5, vehicle=gliding)
    assert m.state is FlightState.CONNECTED
    assert m.reasons == [
        "not on the releaser: the vehicle is at x +2.40, y +0.30 m, 1.10 m up, 2.45 m from the"
        " release pose (x 0, y 0, 1.5 m up; tolerance 0.15 m)"
    ]
    assert "not on the releaser" in m.refusal(IntentKind.ARM)


def test_refusal_says_what_apply_intent_would_without_applying_it():
    m = _connected()
    m.on_rates(GOOD, 0.01, 1.0, vehicle=_check())
    events = len(m.events)
    assert m.refusal(IntentKind.ARM) == "" and m.refusal(IntentKind.ABORT) == ""
    assert m.refusal(IntentKind.RELEASE) == "release refused: state is READY, not ARMED"
    assert m.refusal(IntentKind.RESET_ABORT).startswith("reset refused: nothing to reset")
    assert len(m.events) == events and m.state is FlightState.READY, "nothing applied"
    for kind in (IntentKind.RELEASE, IntentKind.RESET_ABORT):
        said = m.refusal(kind)
        decision = m.apply_intent(Intent(kind), 1.1)
        assert not decision.accepted and decision.reason == said
    m.apply_intent(Intent(IntentKind.ARM), 1.2)
    m.on_device_state(DeviceState.ARMED, 1.3)
    assert m.refusal(IntentKind.RELEASE) == ""
    assert m.refusal(IntentKind.MODE) == "mode change refused while ARMED"
    m.apply_intent(Intent(IntentKind.ABORT), 1.4)
    latched = "arm refused: not READY (abort latched (operator abort); reset it first)"
    assert m.refusal(IntentKind.ARM) == latched


def test_the_buttons_are_disabled_with_the_stations_reason_or_for_a_watcher():
    from ui.controls import button_reasons

    snap = StationSnapshot(
        state="READY",
        refusals={"arm": "", "release": "release refused: state is READY, not ARMED",
                  "abort": "", "reset-abort": "reset refused: nothing", "mode": ""},
    )  # fmt: skip
    holder = button_reasons(snap, holds_control=True, holder=4)
    assert holder["arm"] == "" and holder["abort"] == "" and holder["mode"] == ""
    assert holder["release"] == "release refused: state is READY, not ARMED"
    assert holder["fly-again"] == ""
    watcher = button_reasons(snap, holds_control=False, holder=4)
    assert watcher["abort"] == "", "Abort is never disabled"
    assert watcher["arm"].startswith("watching: browser #4 holds control")
    assert watcher["release"].startswith("release refused"), "the station's reason first"
    flying = button_reasons(StationSnapshot(state="FLYING"), holds_control=True, holder=4)
    assert flying["fly-again"].startswith("fly again refused while FLYING")
