"""Whole flights of the real-time station against an emulator process with injected faults.

`fly_with_faults(toml, tmp_path)` writes the faults file (sim_device/faults.py), starts
`rgblimp device-emulator --realtime --faults FILE` (EmulatedVehicle) and an `auto_fly` station
(StationRuntime, the PID unless told) against it over real UDP on 127.0.0.1, waits for the
flight's end, stops both and returns its `Figures`: how it ended, where, what the link lost and
what the safety supervisor did. `Figures.row()` is one line of the fault-matrix table
(docs/experiments.md, Fault matrix) and is printed by the tests (`pytest -s` shows it).

`TruthRecorder` keeps every ground-truth record the emulator publishes, with the test's
monotonic receive time, for the failsafe timings on the device's own clock.
"""

from __future__ import annotations

import socket
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from firmware_protocol import truth_wire
from station.params.vehicle import load_vehicle
from station.runtime.flight_log import read_log
from station.runtime.loop import StationConfig, StationRuntime
from station.simulation.emulated_vehicle import EmulatedVehicle

FLIGHT_TIMEOUT_S = 60.0


@dataclass
class Figures:
    name: str
    state: str
    end: str
    """The end reason (arena-end, ...) or the abort's, in words."""
    final_abs_y_m: float
    flight_s: float
    setpoints_sent: int
    setpoints_accepted: int
    """By the device's current boot."""
    station_loss: float
    """Downlink loss the station measured (sequence gaps), 0..1."""
    station_seen: dict[str, int]
    """Reordered and duplicate frames the station saw (and refused as replays)."""
    device_rejected: dict[str, int]
    """What the device refused, by reason (REPLAY: a duplicate, or overtaken)."""
    uplink_lost: int
    downlink_lost: int
    vetoes: dict[str, int]
    clamps: int
    unanswered: int
    """Commands left unanswered after all their attempts."""
    device_state: str
    """The emulator's state when it stopped."""
    events: list[str] = field(repr=False, default_factory=list)
    log: dict[str, list[dict[str, Any]]] = field(repr=False, default_factory=dict)
    truth: list[tuple[float, dict[str, Any]]] = field(repr=False, default_factory=list)
    """With `record_truth`: every ground-truth record, with the test's monotonic receive time."""
    snapshots: list[tuple[float, Any]] = field(repr=False, default_factory=list)
    """With `record_truth`: the station's snapshot whenever its boot id or state changed."""

    @property
    def normal_end(self) -> bool:
        return self.state == "ENDED" and self.end == "arena-end"

    def row(self) -> str:
        vetoes = ", ".join(f"{k} {n}" for k, n in sorted(self.vetoes.items())) or "none"
        seen = ", ".join(f"{k} {n}" for k, n in self.station_seen.items())
        refused = ", ".join(f"{k} {n}" for k, n in sorted(self.device_rejected.items())) or "none"
        return (
            f"| {self.name} | {self.state} {self.end} | {self.final_abs_y_m:.3f} m |"
            f" {self.flight_s:.1f} s | {self.setpoints_accepted}/{self.setpoints_sent} |"
            f" up {self.uplink_lost}, down {self.downlink_lost} ({100 * self.station_loss:.0f} %"
            f" seen; {seen}) | device refused {refused} | vetoes: {vetoes}; clamps"
            f" {self.clamps}; unanswered {self.unanswered} | {self.device_state} |"
        )


def fly_with_faults(
    faults_toml: str,
    tmp_path: Path,
    *,
    name: str = "",
    seed: int = 0,
    controller: str = "pid",
    emulator_args: tuple[str, ...] = (),
    during: Any = None,
    record_truth: bool = False,
    **config: Any,
) -> Figures:
    """One auto flight with the faults; `during(runtime, vehicle)` runs once the station is
    started (e.g. to inject a solver failure). The station logs to tmp_path/<name>.mcap.
    `record_truth`: keep the ground truth and the station's state changes, timed."""
    faults = tmp_path / f"{name or 'faults'}.toml"
    faults.write_text(faults_toml)
    log = tmp_path / f"{name or 'flight'}.mcap"
    vehicle = EmulatedVehicle(seed=seed, extra_args=("--faults", str(faults), *emulator_args))
    runtime = None
    recorder = TruthRecorder(vehicle.truth_port) if record_truth else None
    snapshots: list[tuple[float, Any]] = []
    try:
        runtime = StationRuntime(
            StationConfig(device_uri=vehicle.device_uri, mocap_uri=vehicle.mocap_uri,
                          key=vehicle.key, controller=controller, auto_fly=True,
                          log_path=str(log), **config),
            load_vehicle("rgblimp-q"),
        )  # fmt: skip
        runtime.start()
        if during is not None:
            during(runtime, vehicle)
        deadline = time.monotonic() + FLIGHT_TIMEOUT_S
        while not runtime.finished.wait(0.005 if record_truth else 0.1):
            if record_truth:
                snap, last = runtime.snapshot(), snapshots[-1][1] if snapshots else None
                if last is None or (snap.boot_id, snap.state) != (last.boot_id, last.state):
                    snapshots.append((time.monotonic(), snap))
            if time.monotonic() > deadline:
                snap = runtime.snapshot()
                raise AssertionError(f"{name}: no end within {FLIGHT_TIMEOUT_S} s: {snap}")
        if record_truth:
            snapshots.append((time.monotonic(), runtime.snapshot()))
    finally:
        if runtime is not None:
            runtime.stop()
        emulator = vehicle.stop()
        if recorder is not None:
            recorder.close()
    snap = runtime.snapshot()
    track = runtime.track
    counters = snap.counters
    texts = [text for _, text in runtime.machine.events] + list(snap.events)
    return Figures(
        name=name,
        state=snap.state,
        end=snap.end_reason or snap.abort_reason,
        final_abs_y_m=abs(float(track[-1].x[1])) if track else float("nan"),
        flight_s=track[-1].t_s if track else 0.0,
        setpoints_sent=counters["setpoints sent"],
        setpoints_accepted=emulator.get("setpoints_accepted", -1),
        station_loss=snap.link.get("loss_ratio", 0.0),
        station_seen={k: snap.link.get(k, 0) for k in ("reordered", "duplicates")},
        device_rejected=dict(emulator.get("rejected", {})),
        uplink_lost=emulator.get("uplink_lost", -1),
        downlink_lost=emulator.get("downlink_lost", -1),
        vetoes=dict(counters.get("vetoes", {})),
        clamps=counters.get("clamps", 0),
        unanswered=sum("unanswered after" in t for t in texts),
        device_state=emulator.get("state", "?"),
        events=texts,
        log=read_log(log),
        truth=[] if recorder is None else recorder.records,
        snapshots=snapshots,
    )


class TruthRecorder:
    """Every ground-truth record from `port` (127.0.0.1), as (monotonic receive time, record)."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.05)
        self.records: list[tuple[float, dict[str, Any]]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="truth-recorder", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            self.records.append((time.monotonic(), truth_wire.decode(data)))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.sock.close()

    def __enter__(self) -> TruthRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
