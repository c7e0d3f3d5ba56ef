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
