"""The flight state machine (station/runtime/flight_state.py): readiness, arming, the abort
latch."""

from __future__ import annotations

import pytest

from firmware_protocol.messages import DeviceState
from station.runtime.flight_state import (
    FlightState,
    FlightStateMachine,
    Intent,
    IntentKind,
    RateWindow,
    readiness_reasons,
)

GOOD = {"device heartbeat": 10.0, "telemetry": 50.0, "mocap": 60.0}


def _ready() -> FlightStateMachine:
    m = FlightStateMachine()
    m.on_identity(boot_id=7, t_s=0.0)
    m.on_device_state(DeviceState.DISARMED, 0.1)
    m.on_rates(GOOD, link_age_s=0.01, t_s=1.0)
    assert m.state is FlightState.READY
    return m


def _flying() -> FlightStateMachine:
    m = _ready()
    assert m.apply_intent(Intent(IntentKind.ARM), 1.1).accepted
    m.on_device_state(DeviceState.ARMED, 1.2)
    assert m.apply_intent(Intent(IntentKind.RELEASE), 1.3).accepted
    m.on_device_state(DeviceState.RELEASED, 1.4)
    assert m.state is FlightState.FLYING
    return m


def test_connected_is_not_ready_until_every_rate_is_in_its_band_and_says_why():
    m = FlightStateMachine()
    assert m.apply_intent(Intent(IntentKind.ARM), 0.0).reason.startswith("arm refused")
    m.on_identity(1, 0.0)
    assert m.state is FlightState.CONNECTED
    m.on_rates({**GOOD, "mocap": 0.0}, 0.01, 0.5)
    assert m.state is FlightState.CONNECTED
    decision = m.apply_intent(Intent(IntentKind.ARM), 0.6)
    assert not decision.accepted and "no mocap received" in decision.reason
    m.on_rates({**GOOD, "telemetry": 400.0}, 0.01, 0.7)
    assert m.reasons == ["telemetry at 400 Hz, outside 25-100 Hz"]
    m.on_rates(GOOD, 0.01, 0.8)
    assert m.state is FlightState.READY and m.reasons == []
    m.on_rates({**GOOD, "device heartbeat": 2.0}, 0.01, 0.9)
    assert m.state is FlightState.CONNECTED


def test_silent_link_disconnects_an_idle_station_and_aborts_a_flight():
    m = _ready()
    m.on_rates(GOOD, link_age_s=1.5, t_s=2.0)
    assert m.state is FlightState.DISCONNECTED
    assert m.reasons[0] == "device link lost: nothing received for 1.5 s"
    m.on_rates(GOOD, link_age_s=0.02, t_s=3.0)
    assert m.state is FlightState.READY, "the same device heard again reconnects"
    m = _flying()
    m.on_rates(GOOD, link_age_s=1.2, t_s=3.0)
    assert m.state is FlightState.ABORTED and "device link lost" in m.abort_reason


@pytest.mark.parametrize("stage", ["disconnected", "ready", "armed", "flying", "ended"])
def test_abort_works_from_every_state_and_latches_until_reset_while_disarmed(stage):
    m = {"disconnected": FlightStateMachine, "ready": _ready, "flying": _flying}.get(
        stage, _flying
    )()
    if stage == "armed":
        m = _ready()
        m.apply_intent(Intent(IntentKind.ARM), 1.1)
        m.on_device_state(DeviceState.ARMED, 1.2)
    if stage == "ended":
        m.end_flight("arena-end", 5.0)
        assert m.state is FlightState.ENDED
    assert m.apply_intent(Intent(IntentKind.ABORT), 6.0).accepted
    assert m.state is FlightState.ABORTED and m.abort_reason == "operator abort"
    m.on_rates(GOOD, 0.01, 6.1)
    m.on_device_state(DeviceState.DISARMED, 6.2)
    assert m.state is FlightState.ABORTED, "neither rates nor the device clear the latch"
    assert "abort latched" in m.apply_intent(Intent(IntentKind.ARM), 6.3).reason
    assert not m.apply_intent(Intent(IntentKind.RELEASE), 6.3).accepted
    m.device_state = DeviceState.RELEASED
    assert "not disarmed" in m.apply_intent(Intent(IntentKind.RESET_ABORT), 6.4).reason
    m.on_device_state(DeviceState.ABORTED, 6.5)
    assert m.apply_intent(Intent(IntentKind.RESET_ABORT), 6.6).accepted
    assert m.state is FlightState.ABORTED and m.reset_pending, "until the device leaves ABORTED"
    m.on_device_state(DeviceState.ABORTED, 6.7)  # telemetry sent before the device reset
    assert m.state is FlightState.ABORTED and m.reset_pending
    m.on_device_state(DeviceState.DISARMED, 6.8)
    expected = FlightState.DISCONNECTED if stage == "disconnected" else FlightState.CONNECTED
    assert m.state is expected and m.abort_reason == ""


def test_device_abort_or_self_disarm_in_flight_latches_abort():
    m = _flying()
    m.on_device_state(DeviceState.DISARMED, 2.0)
    assert m.state is FlightState.ABORTED and "disarmed itself" in m.abort_reason
    m = _ready()
    m.on_device_state(DeviceState.ABORTED, 2.0)
    assert m.state is FlightState.ABORTED and m.abort_reason == "the device reports ABORTED"


def test_a_reboot_in_flight_aborts_and_a_reboot_when_idle_reconnects():
    m = _flying()
    m.on_identity(boot_id=8, t_s=2.0)
    assert m.state is FlightState.ABORTED and "rebooted" in m.abort_reason
    m = _ready()
    m.on_identity(boot_id=9, t_s=2.0)
    assert m.state is FlightState.CONNECTED and m.boot_id == 9
    assert any("device rebooted (boot id 7 -> 9)" in text for _, text in m.events)


def test_release_needs_armed_and_mode_changes_are_refused_in_flight():
    m = _ready()
    assert "not ARMED" in m.apply_intent(Intent(IntentKind.RELEASE), 1.0).reason
    assert m.apply_intent(Intent(IntentKind.MODE, "open-loop"), 1.0).accepted
    assert m.mode == "open-loop"
    m = _flying()
    assert not m.apply_intent(Intent(IntentKind.MODE, "pid"), 2.0).accepted


def test_rate_window_counts_the_last_second():
    w = RateWindow(window_s=1.0)
    for k in range(120):
        w.add(k / 60)
    assert w.rate_hz(2.0) == pytest.approx(60, abs=1)
    assert w.rate_hz(5.0) == 0.0
    assert readiness_reasons({}, FlightStateMachine().bands)[0].startswith("no device heartbeat")


@pytest.mark.parametrize("device", [DeviceState.ARMED, DeviceState.RELEASED])
def test_a_vehicle_armed_under_another_session_is_never_adopted(device):
    m = _ready()
    assert m.vouches
    m.on_device_state(device, 1.1)  # e.g. a station killed in flight, within the 1 s failsafe
    assert m.state is FlightState.CONNECTED and m.foreign and not m.vouches
    assert "under another session" in m.reasons[0] and "Abort stops it now" in m.reasons[0]
    assert any("no heartbeat and no setpoint" in text for _, text in m.events)
    m.on_device_state(device, 1.15)
    m.on_rates(GOOD, 0.01, 1.2)
    assert m.state is FlightState.CONNECTED and "under another session" in m.reasons[0]
    decision = m.apply_intent(Intent(IntentKind.ARM), 1.25)
    assert not decision.accepted and "under another session" in decision.reason
    for later in (DeviceState.ARMED, DeviceState.RELEASED):
        m.on_device_state(later, 1.3)
        assert m.state is FlightState.CONNECTED
    assert m.apply_intent(Intent(IntentKind.RELEASE), 1.35).reason.startswith("release refused")
    m.on_device_state(DeviceState.DISARMED, 1.4)  # its watchdog disarmed it
    assert not m.foreign and m.vouches
    m.on_rates(GOOD, 0.01, 1.5)
    assert m.state is FlightState.READY and m.reasons == []
    assert m.apply_intent(Intent(IntentKind.ARM), 1.6).accepted
    m.on_device_state(DeviceState.ARMED, 1.7)
    assert m.state is FlightState.ARMED and not m.foreign, "armed by this station: its own"


def test_abort_still_works_on_a_vehicle_armed_elsewhere():
    m = _ready()
    m.on_device_state(DeviceState.RELEASED, 1.1)
    assert m.apply_intent(Intent(IntentKind.ABORT), 1.2).accepted
    assert m.state is FlightState.ABORTED and m.foreign
    m.on_device_state(DeviceState.ABORTED, 1.3)
    assert not m.foreign and m.state is FlightState.ABORTED


def test_a_vehicle_armed_before_the_station_connected_is_foreign_from_the_start():
    m = FlightStateMachine()
    assert not m.vouches, "no heartbeat before the device's state is known"
    m.on_identity(boot_id=7, t_s=0.0)
    m.on_device_state(DeviceState.RELEASED, 0.1)
    m.on_rates(GOOD, 0.01, 1.0)
    assert m.state is FlightState.CONNECTED and m.foreign


def test_only_this_stations_own_arm_and_release_confirm_armed_and_flying():
    m = _ready()
    assert m.apply_intent(Intent(IntentKind.ARM), 1.1).accepted
    m.arm_failed(1.15)  # refused by the device: a later ARMED is someone else's
    m.on_device_state(DeviceState.ARMED, 1.2)
    assert m.state is FlightState.CONNECTED and m.foreign
    m = _ready()
    assert m.apply_intent(Intent(IntentKind.ARM), 1.1).accepted
    m.on_device_state(DeviceState.DISARMED, 1.15)  # telemetry sent before the Arm arrived
    m.on_device_state(DeviceState.ARMED, 1.2)
    assert m.state is FlightState.ARMED
    m.on_device_state(DeviceState.RELEASED, 1.3)  # nobody here released it
    assert m.state is FlightState.ABORTED and "did not release it" in m.abort_reason


def test_the_device_winding_down_after_its_flight_is_not_called_foreign():
    m = _flying()
    m.end_flight("arena-end", 5.0)
    m.on_device_state(DeviceState.RELEASED, 5.05)  # before the Disarm lands
    assert m.state is FlightState.ENDED and not m.foreign


def test_an_unanswered_release_disarms_and_never_flies():
    m = _ready()
    assert m.apply_intent(Intent(IntentKind.ARM), 1.1).accepted
    m.on_device_state(DeviceState.ARMED, 1.2)
    assert m.apply_intent(Intent(IntentKind.RELEASE), 1.3).accepted
    assert m.command_unanswered("Release", 3.3), "the runtime must send Disarm"
    assert m.state is FlightState.CONNECTED and not m.vouches
    assert any("release unanswered" in text and "Disarm sent" in text for _, text in m.events)
    m.on_device_state(DeviceState.ARMED, 3.35)  # before the Disarm lands: ours, not foreign
    m.on_rates(GOOD, 0.01, 3.4)
    assert m.state is FlightState.CONNECTED and not m.foreign
    assert m.reasons[0].startswith("waiting for the device to report DISARMED")
    assert not m.apply_intent(Intent(IntentKind.RELEASE), 3.45).accepted
    m.on_device_state(DeviceState.DISARMED, 3.5)
    m.on_rates(GOOD, 0.01, 3.6)
    assert m.state is FlightState.READY and m.vouches
    assert not m.command_unanswered("Release", 3.7), "nothing pending: nothing to disarm"


def test_a_release_that_arrived_with_every_answer_lost_aborts():
    m = _ready()
    assert m.apply_intent(Intent(IntentKind.ARM), 1.1).accepted
    m.on_device_state(DeviceState.ARMED, 1.2)
    assert m.apply_intent(Intent(IntentKind.RELEASE), 1.3).accepted
    assert m.command_unanswered("Release", 3.3)
    m.on_device_state(DeviceState.RELEASED, 3.35)
    assert m.state is FlightState.ABORTED and "gave the release up" in m.abort_reason


def test_an_unanswered_arm_disarms_and_its_late_armed_is_not_foreign():
    m = _ready()
    assert m.apply_intent(Intent(IntentKind.ARM), 1.1).accepted
    assert m.command_unanswered("Arm", 3.1)
    m.on_device_state(DeviceState.ARMED, 3.2)  # the Arm did arrive; its Acks were lost
    assert m.state is FlightState.CONNECTED and not m.foreign and not m.vouches
    m.on_device_state(DeviceState.DISARMED, 3.3)
    m.on_rates(GOOD, 0.01, 3.4)
    assert m.state is FlightState.READY
    assert not m.command_unanswered("Abort", 3.5)
