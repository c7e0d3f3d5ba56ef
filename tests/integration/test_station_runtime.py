"""The real-time station flying the emulator process over real UDP on 127.0.0.1.

Short flights with the PID (cheap on 2 cores). Nothing asserts on speed: waits have generous
deadlines and figures (rates, counts) are read from the snapshot, the log and the emulator.
"""

from __future__ import annotations

import time

from station.runtime.flight_log import read_log
from station.runtime.flight_state import Intent, IntentKind
from tests.integration.station_fixtures import live_station, wait_for


def test_arming_is_refused_with_a_reason_until_mocap_flows():
    with live_station(mocap_flows=False) as (runtime, _vehicle):
        snap = wait_for(runtime, lambda s: s.device_state == "DISARMED", what="telemetry")
        wait_for(runtime, lambda s: s.rates_hz.get("telemetry", 0) > 25, what="telemetry rate")
        runtime.submit(Intent(IntentKind.ARM))
        snap = wait_for(runtime, lambda s: "arm refused" in s.notice, what="arm refusal")
        assert snap.state == "CONNECTED"
        assert "mocap" in snap.notice and "not READY" in snap.notice
        assert any("mocap" in reason for reason in snap.readiness_reasons)
        time.sleep(0.3)
        snap = runtime.snapshot()
        assert snap.device_state == "DISARMED", "the station must not have sent Arm"

        runtime.submit(Intent(IntentKind.MODE, "open-loop"))  # built off the loop, then swapped
        wait_for(runtime, lambda s: s.controller == "open-loop", what="controller change")
        assert type(runtime.pair[1]).__name__ == "OpenLoopController"


def test_flight_abort_latch_reset_and_the_log_has_every_sample(tmp_path):
    log = tmp_path / "flight.mcap"
    with live_station(log_path=str(log)) as (runtime, vehicle):
        wait_for(runtime, lambda s: s.state == "READY", what="READY")
        runtime.submit(Intent(IntentKind.ARM))
        wait_for(runtime, lambda s: s.state == "ARMED" and s.device_state == "ARMED", what="ARMED")
        runtime.submit(Intent(IntentKind.RELEASE))
        start = wait_for(runtime, lambda s: s.state == "FLYING", what="FLYING")
        x0 = start.pose_ned[0]
        snap = wait_for(
            runtime, lambda s: s.pose_ned[0] > x0 + 0.3, timeout=8, what="forward motion"
        )
        assert snap.device_state == "RELEASED" and snap.applied[0] > 0, snap.applied
        assert snap.counters["setpoints sent"] > 20

        runtime.submit(Intent(IntentKind.ABORT))
        snap = wait_for(runtime, lambda s: s.device_state == "ABORTED", what="device ABORTED")
        assert snap.state == "ABORTED" and snap.abort_reason == "operator abort"
        sent = snap.counters["setpoints sent"]
        runtime.submit(Intent(IntentKind.ARM))
        runtime.submit(Intent(IntentKind.RELEASE))
        time.sleep(0.4)
        snap = runtime.snapshot()
        assert snap.state == "ABORTED" and snap.device_state == "ABORTED", "the abort latches"
        assert snap.counters["setpoints sent"] == sent, "no setpoints while aborted"
        assert any("arm refused" in e and "abort latched" in e for e in snap.events), snap.events

        runtime.submit(Intent(IntentKind.RESET_ABORT))
        wait_for(runtime, lambda s: s.device_state == "DISARMED", what="device reset")
        # Reset mid-glide: connected, and not READY while the blimp is off the releaser.
        snap = wait_for(
            runtime,
            lambda s: (
                s.state == "CONNECTED"
                and any(r.startswith("not on the releaser") for r in s.readiness_reasons)
            ),
            what="not READY off the releaser after the reset",
        )
        assert not snap.abort_reason
        runtime.stop()
        received = runtime.sources.frames
        commands = runtime.counters["setpoints sent"]
        emulator = vehicle.stop()

    records = read_log(log)
    frames = [r["frame_number"] for r in records["/mocap"]]
    assert len(frames) == received > 60
    assert frames == sorted(set(frames)), "each frame once, in order"
    assert emulator["mocap_sent"] - received <= 10, "loopback loses nothing but the last frames"
    assert len(records["/command"]) == commands
    assert sum(r["type"] == "Telemetry" for r in records["/telemetry"]) > 40
    texts = [r["text"] for r in records["/events"]]
    assert any("FLYING -> ABORTED: operator abort" in t for t in texts), texts
    assert records["/truth"] and records["/estimate"]


def test_killing_the_emulator_in_flight_is_reported_as_link_lost():
    with live_station() as (runtime, vehicle):
        wait_for(runtime, lambda s: s.state == "READY", what="READY")
        runtime.submit(Intent(IntentKind.ARM))
        wait_for(runtime, lambda s: s.state == "ARMED", what="ARMED")
        runtime.submit(Intent(IntentKind.RELEASE))
        wait_for(runtime, lambda s: s.state == "FLYING", what="FLYING")
        vehicle.proc.kill()
        snap = wait_for(runtime, lambda s: s.state == "ABORTED", timeout=5, what="abort")
        assert "link lost" in snap.abort_reason or "mocap lost" in snap.abort_reason
        snap = wait_for(
            runtime,
            lambda s: any("device link lost" in r for r in s.readiness_reasons),
            timeout=5,
            what="link-lost reason",
        )
        assert "nothing received for" in snap.readiness_reasons[0]


def test_a_disk_that_fills_mid_flight_keeps_the_flight_going_then_arming_is_refused(tmp_path):
    from tests.unit.test_flight_log import _fill_disk_under

    log = tmp_path / "flight.mcap"
    with live_station(log_path=str(log), auto_fly=True, max_flight_s=3.0) as (runtime, _v):
        wait_for(runtime, lambda s: s.state == "FLYING", what="FLYING")
        # The log writes a chunk once its oldest record is 0.5 s old (station/runtime/
        # flight_log.py): let the take-off's commands reach the disk before it fills.
        time.sleep(0.7)
        _fill_disk_under(runtime.log)  # /dev/full under the log's descriptor: ENOSPC from now
        snap = wait_for(
            runtime, lambda s: s.counters["log write failures"] > 0, what="a failed log write"
        )
        sent = snap.counters["setpoints sent"]
        snap = wait_for(
            runtime,
            lambda s: s.counters["setpoints sent"] > sent + 20 or s.state != "FLYING",
            what="setpoints after the failure",
        )
        assert snap.state == "FLYING" and snap.counters["setpoints sent"] > sent + 20
        said = [e for e in snap.events if "cannot be written (No space left on device)" in e]
        assert len(said) == 1 and "the flight goes on" in said[0], snap.events
        snap = wait_for(runtime, lambda s: s.state == "ENDED", what="the flight's end")
        assert snap.end_reason == "time-limit"
        assert snap.counters["log write failures"] > 100
        runtime.submit(Intent(IntentKind.RESET_ABORT))
        wait_for(runtime, lambda s: s.state == "CONNECTED", what="reset")
        time.sleep(0.3)
        snap = runtime.snapshot()
        assert snap.state == "CONNECTED", "never READY again without the log asked for"
        assert "no flight without the log asked for" in snap.readiness_reasons[0]
        runtime.submit(Intent(IntentKind.ARM))
        snap = wait_for(runtime, lambda s: "arm refused" in s.notice, what="arm refusal")
        assert "cannot be written" in snap.notice
        assert runtime.log.failure == "No space left on device"
    assert read_log(log)["/command"], "what came before the cut reads back"
