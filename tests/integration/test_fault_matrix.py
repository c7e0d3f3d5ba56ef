"""The fault matrix: whole real-time flights against emulator processes with injected faults.

Each test flies the paper's flight (calm air, the PID unless said) with `rgblimp
device-emulator --realtime --faults FILE` and an `auto_fly` station over real UDP on 127.0.0.1
(tests/integration/fault_flights.py), and prints its row of the table (docs/experiments.md,
Fault matrix): how the flight ended, final |y|, setpoints accepted of sent, what the link lost,
what the device refused, what the supervisor did. `pytest -s` shows the rows.

The link-fault flights (loss, bursts, latency, duplication, reordering) are flown
`LINK_PARALLEL` at a time, once for the module (`link_flights`), each test checking its own;
the others one at a time. RGBLIMP_FAULT_TRIALS=20 flies the 20 % loss row with 20 seeds (the
issue's measurement; default 1). The station's SIGKILL (a real `rgblimp station --auto` process) and
the device's reboot are timed on the device's own clock from its ground-truth stream
(firmware_protocol/truth_wire.py).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import pytest

from firmware_protocol.keys import write_key
from station.runtime.flight_log import read_log
from station.simulation.emulated_vehicle import EmulatedVehicle
from tests.integration.device_client import ROOT
from tests.integration.fault_flights import Figures, TruthRecorder, fly_with_faults

TRIALS = int(os.environ.get("RGBLIMP_FAULT_TRIALS", "1"))
LINK_PARALLEL = 3


def _both(**faults: float) -> str:
    """A faults file with the same link faults in both directions."""
    body = "".join(f"{key} = {value}\n" for key, value in faults.items())
    return f"[uplink]\n{body}[downlink]\n{body}"


# name, faults file, least share of the sent setpoints the device must accept
LINK_ROWS = [
    ("loss 5 %", _both(loss_percent=5.0), 0.85),
    # 300 ms bursts: 15 uplink frames (40 Hz setpoints + 10 Hz heartbeats), 18 downlink (50 Hz
    # telemetry + 10 Hz heartbeats), 20 % of the frames lost in all.
    (
        "bursts of 300 ms",
        "[uplink]\nloss_percent = 20.0\nburst_frames = 15.0\n"
        "[downlink]\nloss_percent = 20.0\nburst_frames = 18.0\n",
        0.5,
    ),
    ("latency 50 ± 20 ms", _both(latency_ms=30.0, jitter_ms=40.0), 0.99),
    ("duplication 20 %", _both(duplicate_percent=20.0), 0.99),
    ("reordering 10 %", _both(reorder_percent=10.0, reorder_delay_ms=30.0), 0.8),
]


LOSS_20 = _both(loss_percent=20.0)
LOSS_50 = _both(loss_percent=50.0)


@pytest.fixture(scope="module")
def link_flights(tmp_path_factory) -> dict[str, Figures | BaseException]:
    """Every link-fault flight of the module, flown LINK_PARALLEL at a time: name -> figures
    (or what went wrong, raised by the test of that row)."""
    flights = [(name, faults, 0) for name, faults, _ in LINK_ROWS]
    flights += [(f"loss 20 % seed {seed}", LOSS_20, seed) for seed in range(TRIALS)]
    flights.append(("loss 50 %", LOSS_50, 0))

    def fly(name: str, faults: str, seed: int) -> Figures:
        return fly_with_faults(faults, tmp_path_factory.mktemp("link"), name=name, seed=seed)

    with ThreadPoolExecutor(LINK_PARALLEL) as pool:
        futures = {name: pool.submit(fly, name, faults, seed) for name, faults, seed in flights}
    return {name: future.exception() or future.result() for name, future in futures.items()}


def _flight(link_flights, name: str) -> Figures:
    f = link_flights[name]
    if isinstance(f, BaseException):
        raise f
    print(f"\n{f.row()}")
    return f


@pytest.mark.parametrize(("name", "accepted"), [(r[0], r[2]) for r in LINK_ROWS],
                         ids=[r[0] for r in LINK_ROWS])  # fmt: skip
def test_link_faults_the_flight_reaches_its_normal_end(name, accepted, link_flights):
    _check_link_row(_flight(link_flights, name), accepted)


@pytest.mark.parametrize("seed", range(TRIALS))
def test_under_20_percent_loss_every_flight_arms_releases_and_ends(seed, link_flights):
    _check_link_row(_flight(link_flights, f"loss 20 % seed {seed}"), 0.65)


def _check_link_row(f: Figures, accepted: float) -> None:
    name = f.name
    assert f.normal_end, f.events
    assert f.final_abs_y_m < 0.2
    assert f.setpoints_accepted >= accepted * f.setpoints_sent
    assert f.vetoes == {} and f.clamps == 0, "the PID's commands pass the supervisor untouched"
    assert f.device_state == "DISARMED", "the flight's Disarm got through"
    if "duplication" in name:
        assert f.device_rejected.get("REPLAY", 0) > 20, "every duplicate refused as a replay"
        assert f.station_seen["duplicates"] > 20
    if "reordering" in name:
        assert f.device_rejected.get("REPLAY", 0) > 5, "an overtaken setpoint is stale: refused"
        assert f.station_seen["reordered"] > 5


def test_half_the_frames_lost_both_ways_the_station_stays_safe(link_flights):
    f = _flight(link_flights, "loss 50 %")
    assert 0.4 < f.station_loss < 0.6
    # It flew to the end in 5 of 5 seeds (docs/experiments.md, Fault matrix); whatever happens,
    # it ends worded, with the device safe.
    assert f.normal_end or (f.state == "ABORTED" and f.end), f.events
    assert f.device_state in ("DISARMED", "ABORTED")


def _vetoes_between(log, reason: str, start_s: float, end_s: float) -> int:
    return sum(
        reason in record.get("veto", "")
        for record in log["/command"]
        if start_s <= record.get("t_flight_s", -1.0) < end_s
    )


def test_mocap_gaps_of_50_ms_ride_through_and_of_200_ms_hold(tmp_path):
    f = fly_with_faults("mocap_gaps = [[1.5, 0.05], [3.0, 0.2]]\n", tmp_path, name="mocap gaps")
    print(f"\n{f.row()}")
    assert f.normal_end, f.events
    log = f.log
    assert _vetoes_between(log, "mocap gap", 0.0, 2.9) == 0, "50 ms: flown on the estimate"
    held = _vetoes_between(log, "mocap gap", 3.0, 3.4)
    assert 2 <= held <= 6, f"200 ms: the last command held from 100 ms on ({held} ticks)"
    assert f.vetoes == {"mocap gap": held}
    holding = [r for r in log["/command"] if "mocap gap" in r.get("veto", "")]
    assert all("holding the previous command" in r["veto"] for r in holding)
    assert len({(r["thrust_gf"], r["delta_x_mm"], r["delta_y_mm"]) for r in holding}) == 1


def test_a_mocap_gap_of_1_s_aborts_the_flight(tmp_path):
    f = fly_with_faults("mocap_gaps = [[2.0, 1.0]]\n", tmp_path, name="mocap gap 1 s")
    print(f"\n{f.row()}")
    assert f.state == "ABORTED" and f.end.startswith("mocap lost"), f.events
    last = max(r["t_flight_s"] for r in f.log["/command"] if "t_flight_s" in r)
    print(f"last command {last:.3f} s into the flight: {last - 2.0:.3f} s into the gap")
    assert 0.4 <= last - 2.0 <= 0.6, "the abort at the 0.5 s mocap timeout"
    assert f.device_state == "ABORTED"


def test_an_injected_solver_failure_falls_back_within_the_same_tick(tmp_path):
    failing = range(60, 68)  # eight solves in a row raise, 1.5 s into the flight

    def inject(runtime, _vehicle) -> None:
        backend = runtime.core.controller.backend
        solve, calls = backend.solve, []

        def broken(*args, **kwargs):
            calls.append(1)
            if len(calls) - 1 in failing:
                raise RuntimeError("injected solver failure")
            return solve(*args, **kwargs)

        backend.solve = broken

    f = fly_with_faults("", tmp_path, name="solver failure", controller="mhe-mpc", during=inject)
    print(f"\n{f.row()}")
    assert f.normal_end, f.events
    commands = [r for r in f.log["/command"] if r.get("phase") == "control"]
    failed = [i for i, r in enumerate(commands) if "solver failed" in r["veto"]]
    assert len(failed) == len(failing) and failed == list(range(failed[0], failed[0] + 8))
    for i in failed:  # the failing tick itself sent a command: held, then neutral
        assert "injected solver failure" in commands[i]["veto"]
    held = [commands[i] for i in failed[:3]]
    before = commands[failed[0] - 1]
    key = ("thrust_gf", "delta_x_mm", "delta_y_mm")
    assert all(tuple(r[k] for k in key) == tuple(before[k] for k in key) for r in held)
    assert all("neutral command" in commands[i]["veto"] for i in failed[3:])
    gaps = [b["t_s"] - a["t_s"] for a, b in zip(commands, commands[1:], strict=False)]
    print(f"largest gap between commands {1000 * max(gaps):.1f} ms")
    assert max(gaps) < 0.1, "no tick without a command"
    assert f.vetoes.get("solver failed") == len(failing)


def test_a_device_reboot_mid_flight_is_noticed_and_the_new_boot_gets_no_setpoint(tmp_path):
    f = fly_with_faults("reboot_at_s = [4.0]\n", tmp_path, name="device reboot", record_truth=True)
    print(f"\n{f.row()}")
    assert f.state == "ABORTED" and f.end == "the device rebooted during the flight"
    boots = [r["boot_id"] for _, r in f.truth]
    first, second = boots[0], boots[-1]
    assert first != second and set(boots) == {first, second}
    rebooted_at = next(t for t, r in f.truth if r["boot_id"] == second)
    noticed_at = next(t for t, s in f.snapshots if s.boot_id == second)
    print(f"reboot noticed after {1000 * (noticed_at - rebooted_at):.0f} ms")
    assert noticed_at - rebooted_at <= 0.5
    new_boot = [r for _, r in f.truth if r["boot_id"] == second]
    assert all(r["setpoint_rx_us"] is None for r in new_boot), "no setpoint reached the new boot"
    assert {r["state"] for r in new_boot} <= {"DISARMED", "ABORTED"}
    assert f.setpoints_accepted == 0 and f.device_state == "ABORTED"
    assert any("device rebooted (boot id" in e for e in f.events)


def test_a_station_killed_mid_flight_leaves_the_device_neutral_then_disarmed(tmp_path):
    key_path = tmp_path / "vehicle.key"
    log = tmp_path / "station.mcap"
    with EmulatedVehicle() as vehicle, TruthRecorder(vehicle.truth_port) as truth:
        write_key(key_path, vehicle.key)
        proc = subprocess.Popen(
            [sys.executable, "-m", "station.cli", "station", "--device", vehicle.device_uri,
             "--mocap", vehicle.mocap_uri, "--key", str(key_path), "--controller", "pid",
             "--no-dashboard", "--auto", "--log", str(log)],
            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        try:
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and proc.poll() is None:
                flying = [r for _, r in truth.records[-20:] if r["state"] == "RELEASED"]
                if len(flying) == 20:  # 200 ms into the flight: under the station's control
                    break
                time.sleep(0.02)
            else:
                raise AssertionError(f"the station never flew: {proc.communicate()[1][-2000:]}")
            time.sleep(1.0)
            proc.send_signal(signal.SIGKILL)
            killed_at = time.monotonic()
        finally:
            proc.kill()
            proc.communicate(timeout=10)
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and truth.records[-1][1]["state"] != "DISARMED":
            time.sleep(0.02)
        records = list(truth.records)
    after = [(t, r) for t, r in records if t >= killed_at]
    last = after[-1][1]
    last_frame_us = max(last["setpoint_rx_us"], last["heartbeat_rx_us"])
    neutral_t, neutral = next(
        (t, r) for t, r in after if r["output"] == [0.0, 0.0, 0.0] and r["state"] == "RELEASED"
    )
    disarmed_t, disarmed = next((t, r) for t, r in after if r["state"] == "DISARMED")
    to_neutral_ms = (neutral["uptime_us"] - last_frame_us) / 1000
    to_disarm_ms = (disarmed["uptime_us"] - last_frame_us) / 1000
    print(
        f"\ndevice clock, from the station's last frame: neutral after {to_neutral_ms:.0f} ms"
        f" ({neutral['watchdog']}), disarmed after {to_disarm_ms:.0f} ms ({disarmed['watchdog']});"
        f" wall clock from the SIGKILL: {1000 * (neutral_t - killed_at):.0f} ms,"
        f" {1000 * (disarmed_t - killed_at):.0f} ms"
    )
    assert to_neutral_ms <= 275 and neutral["watchdog"] == "SETPOINT_TIMEOUT"
    assert to_disarm_ms <= 1050 and disarmed["watchdog"] == "LINK_LOST"
    assert any("-> FLYING" in r["text"] for r in read_log(log)["/events"])
