"""Arm and Release whose frames are lost on the radio (a relay that drops them, real UDP).

Each is retried until answered (station/runtime/device_session.py); a Release that stays
unanswered is followed by Disarm, the vehicle never leaves the releaser, and `--auto` arms and
releases again (station/runtime/flight_state.py, `command_unanswered`).
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator

from firmware_protocol.messages import Release, spec_of
from firmware_protocol.timing import COMMAND_ATTEMPTS
from station.params.vehicle import load_vehicle
from station.runtime.loop import AUTO_TRIES, StationConfig, StationRuntime
from station.simulation.emulated_vehicle import EmulatedVehicle
from tests.integration.udp_relay import UdpRelay, msg_id

RELEASE = spec_of(Release).msg_id


@contextlib.contextmanager
def _station_through(relay_drop_up, **config) -> Iterator[tuple[StationRuntime, UdpRelay, list]]:
    """An --auto station flying the emulator through a relay; yields it and a list the test's
    `watch` fills with the device states seen (consecutive repeats folded)."""
    with EmulatedVehicle() as vehicle, UdpRelay(vehicle.ready["udp_port"], relay_drop_up) as relay:
        runtime = StationRuntime(
            StationConfig(device_uri=relay.station_uri, mocap_uri=vehicle.mocap_uri,
                          key=vehicle.key, controller="pid", auto_fly=True, **config),
            load_vehicle("rgblimp-q"),
        )  # fmt: skip
        runtime.start()
        try:
            yield runtime, relay, []
        finally:
            runtime.stop()


def _watch(runtime: StationRuntime, states: list, timeout: float) -> None:
    """Until the station finishes: note every device state the station hears."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not runtime.finished.is_set():
        state = runtime.snapshot().device_state
        if state and (not states or states[-1] != state):
            states.append(state)
        time.sleep(0.005)
    assert runtime.finished.is_set(), f"not finished within {timeout} s: {runtime.snapshot()}"


def test_a_release_lost_every_time_it_is_sent_disarms_then_the_second_try_flies():
    lost = []

    def drop_first_releases(data: bytes) -> bool:
        if msg_id(data) == RELEASE and len(lost) < COMMAND_ATTEMPTS:
            lost.append(data)
            return True
        return False

    with _station_through(drop_first_releases, max_flight_s=1.0) as (runtime, relay, states):
        _watch(runtime, states, timeout=30)
        snap = runtime.snapshot()
    texts = [text for _, text in runtime.machine.events]
    print(f"\nrelease lost {relay.dropped_up}x; device states {states}; end {snap.end_reason}")
    assert relay.dropped_up == COMMAND_ATTEMPTS
    assert any(f"Release unanswered after {COMMAND_ATTEMPTS} attempts" in e for e in snap.events)
    assert any("release unanswered by the device: Disarm sent" in t for t in texts)
    assert states[:4] == ["DISARMED", "ARMED", "DISARMED", "ARMED"], (
        "the vehicle stayed in the releaser and was disarmed before the second arming"
    )
    assert "RELEASED" in states and states.index("RELEASED") == 4
    assert snap.state == "ENDED" and snap.end_reason == "time-limit"


def test_a_release_never_answered_is_given_up_and_the_vehicle_never_released():
    with _station_through(lambda data: msg_id(data) == RELEASE) as (runtime, relay, states):
        _watch(runtime, states, timeout=40)
        snap = runtime.snapshot()
        time.sleep(0.3)
        last = runtime.snapshot().device_state
    print(f"\nrelease lost {relay.dropped_up}x; device states {states}")
    assert relay.dropped_up == AUTO_TRIES * COMMAND_ATTEMPTS
    assert "RELEASED" not in states and states.count("ARMED") == AUTO_TRIES
    assert runtime.exit_reason == "not-released"
    assert any(f"gave up after {AUTO_TRIES} tries" in e for e in snap.events)
    assert runtime.counters["setpoints sent"] > 0, "take-off thrust while ARMED, nothing more"
    assert runtime.track == [], "no flight sample: the vehicle never flew"
    assert last == "DISARMED"
