"""A restarted station never adopts a vehicle it did not arm and release (the emulator over UDP).

Each trial: a `rgblimp station --auto` process arms and releases the emulated vehicle; once it
flies, the station is killed with SIGKILL (no Disarm, no Abort: the device is left RELEASED) and
a second station starts at once against the same emulator with the same key, well inside the
device's 1 s link-loss window. The second must never go ARMED or FLYING nor send a setpoint
while the device reports ARMED or RELEASED, must say why in its readiness reasons (and so on
the dashboard), and must be free to fly it once the device's own watchdog has disarmed it (READY
but for the blimp's pose: it was released, so it is off the releaser,
station/runtime/readiness.py); the emulator ends DISARMED.

RGBLIMP_RESTART_TRIALS=20 runs the issue's measurement (default 3 trials); every trial prints
its figures (`pytest -s`).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from dataclasses import dataclass

from firmware_protocol.keys import write_key
from station.params.vehicle import load_vehicle
from station.runtime.flight_log import read_log
from station.runtime.loop import StationConfig, StationRuntime
from station.simulation.emulated_vehicle import EmulatedVehicle
from tests.integration.device_client import ROOT
from ui.dashboard import status_markdown

TRIALS = int(os.environ.get("RGBLIMP_RESTART_TRIALS", "3"))


@dataclass
class Trial:
    adopted: bool
    saw_foreign: bool
    """The second station saw the device ARMED or RELEASED and said it was another session's."""
    heard_after_s: float
    """From the SIGKILL to the second station's first sight of the armed device."""
    ready_after_s: float
    setpoints: int
    dashboard_said: bool
    emulator_state: str


def _fly_and_kill(vehicle: EmulatedVehicle, key_path: str, log: str) -> float:
    """A station process that armed and released the vehicle, killed in flight: when."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "station.cli", "station", "--device", vehicle.device_uri,
         "--mocap", vehicle.mocap_uri, "--key", key_path, "--controller", "pid",
         "--no-dashboard", "--auto", "--log", log],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            if os.path.exists(log) and any(
                "-> FLYING" in r["text"] for r in read_log(log)["/events"]
            ):
                break
            time.sleep(0.02)
        else:
            raise AssertionError(f"the first station never flew: {proc.communicate()[1][-2000:]}")
    finally:
        proc.kill()
        proc.communicate(timeout=10)
    return time.monotonic()


def _restart(vehicle: EmulatedVehicle, killed_at: float) -> tuple[Trial, StationRuntime]:
    runtime = StationRuntime(
        StationConfig(device_uri=vehicle.device_uri, mocap_uri=vehicle.mocap_uri,
                      key=vehicle.key, controller="pid"),
        load_vehicle("rgblimp-q"),
    )  # fmt: skip
    runtime.start()
    adopted = saw_foreign = dashboard_said = False
    heard_after = ready_after = float("nan")
    try:
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline:
            snap = runtime.snapshot()
            armed = snap.device_state in ("ARMED", "RELEASED")
            adopted |= (
                snap.state in ("ARMED", "FLYING") or snap.counters.get("setpoints sent", 0) > 0
            )
            if armed and any("under another session" in r for r in snap.readiness_reasons):
                if not saw_foreign:
                    heard_after = time.monotonic() - killed_at
                saw_foreign = True
                dashboard_said |= "RELEASED (flying) under another session" in status_markdown(snap)
            pose_only = all(r.startswith(("not on the releaser", "altitude"))
                            for r in snap.readiness_reasons)  # fmt: skip
            if (
                snap.state in ("READY", "CONNECTED")
                and pose_only
                and (snap.device_state == "DISARMED")
            ):
                ready_after = time.monotonic() - killed_at
                break
            time.sleep(0.005)
    finally:
        runtime.stop()
    texts = [text for _, text in runtime.machine.events]
    adopted |= any(t.endswith(("-> ARMED", "-> FLYING")) for t in texts)
    setpoints = runtime.counters["setpoints sent"]
    return Trial(adopted or setpoints > 0, saw_foreign, heard_after, ready_after, setpoints,
                 dashboard_said, ""), runtime  # fmt: skip


def test_a_restarted_station_never_adopts_the_vehicle_a_killed_one_released(tmp_path):
    trials = []
    for k in range(TRIALS):
        with EmulatedVehicle() as vehicle:
            key_path = tmp_path / f"vehicle{k}.key"
            write_key(key_path, vehicle.key)
            killed_at = _fly_and_kill(vehicle, str(key_path), str(tmp_path / f"first{k}.mcap"))
            trial, second = _restart(vehicle, killed_at)
            trial.emulator_state = vehicle.stop().get("state", "?")
        print(f"trial {k + 1}: {trial}")
        trials.append(trial)
        assert not trial.adopted, (trial, [t for _, t in second.machine.events])
        assert trial.saw_foreign and trial.dashboard_said, (trial, second.snapshot().events)
        assert trial.heard_after_s < 1.0, "the second station reached the device in the window"
        assert trial.ready_after_s < 5.0 and trial.setpoints == 0
        assert trial.emulator_state == "DISARMED"
    adopted = sum(t.adopted for t in trials)
    worst = max(t.ready_after_s for t in trials)
    print(f"{adopted} of {len(trials)} restarted stations adopted the vehicle; READY again at"
          f" most {worst:.2f} s after the kill")  # fmt: skip


def test_abort_still_stops_a_vehicle_flying_under_another_session(tmp_path):
    from station.runtime.flight_state import Intent, IntentKind
    from tests.integration.station_fixtures import wait_for

    with EmulatedVehicle() as vehicle:
        key_path = tmp_path / "vehicle.key"
        write_key(key_path, vehicle.key)
        killed_at = _fly_and_kill(vehicle, str(key_path), str(tmp_path / "first.mcap"))
        runtime = StationRuntime(
            StationConfig(device_uri=vehicle.device_uri, mocap_uri=vehicle.mocap_uri,
                          key=vehicle.key, controller="pid"),
            load_vehicle("rgblimp-q"),
        )  # fmt: skip
        runtime.start()
        try:
            wait_for(runtime, lambda s: s.device_state == "RELEASED", what="the foreign vehicle")
            runtime.submit(Intent(IntentKind.ABORT))
            snap = wait_for(runtime, lambda s: s.device_state == "ABORTED", what="device ABORTED")
            aborted_after_s = time.monotonic() - killed_at
            assert snap.state == "ABORTED" and snap.counters["setpoints sent"] == 0
        finally:
            runtime.stop()
        emulator = vehicle.stop()
    assert aborted_after_s < 0.9, "aborted by the station, before the device's own watchdog"
    assert emulator["state"] == "ABORTED", emulator
