"""The real-time station flying the emulator process over a real Zenoh session on 127.0.0.1.

The same station and emulator as tests/integration/test_station_runtime.py; only the device link
differs: the emulator's session listens on a free loopback TCP port (multicast scouting off, a
key prefix of its own), the station's connects to it. Mocap stays on UDP. Every session closes
with the runtime and the child.
"""

from __future__ import annotations

import time

from station.runtime.flight_state import Intent, IntentKind
from tests.integration.station_fixtures import live_station, wait_for


def test_over_zenoh_the_station_arms_flies_and_the_abort_latches():
    with live_station(transport="zenoh") as (runtime, vehicle):
        assert runtime.config.device_uri.startswith("zenoh://")
        wait_for(runtime, lambda s: s.state == "READY", what="READY over Zenoh")
        runtime.submit(Intent(IntentKind.ARM))
        wait_for(runtime, lambda s: s.device_state == "ARMED", what="ARMED")
        runtime.submit(Intent(IntentKind.RELEASE))
        start = wait_for(runtime, lambda s: s.state == "FLYING", what="FLYING")
        x0 = start.pose_ned[0]
        snap = wait_for(runtime, lambda s: s.pose_ned[0] > x0 + 0.3, timeout=8, what="motion")
        assert snap.device_state == "RELEASED" and snap.applied[0] > 0
        assert snap.rates_hz.get("telemetry", 0) > 25, snap.rates_hz
        runtime.submit(Intent(IntentKind.ABORT))
        wait_for(runtime, lambda s: s.device_state == "ABORTED", what="device ABORTED")
        sent = runtime.snapshot().counters["setpoints sent"]
        runtime.submit(Intent(IntentKind.ARM))
        time.sleep(0.4)
        snap = runtime.snapshot()
        assert snap.state == "ABORTED" and snap.device_state == "ABORTED", "the abort latches"
        assert snap.counters["setpoints sent"] == sent
        runtime.stop()
        summary = vehicle.stop()
    assert summary["setpoints_accepted"] > 20, summary


def test_over_zenoh_a_vanished_device_is_reported_as_link_lost():
    with live_station(transport="zenoh") as (runtime, vehicle):
        wait_for(runtime, lambda s: s.state == "READY", what="READY over Zenoh")
        vehicle.proc.kill()
        snap = wait_for(
            runtime,
            lambda s: any("nothing received for" in r for r in s.readiness_reasons),
            timeout=5,
            what="link-lost reason",
        )
        assert snap.state != "READY"
