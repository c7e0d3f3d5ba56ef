"""The flight log: every sample of a real-time flight, written as it happens, in MCAP.

MCAP (mcap.dev; Foxglove and the `mcap` Python package read it) with one JSON-encoded channel per
kind of record: /mocap (every pose received), /estimate, /command (every setpoint sent, with the
controller's proposal and the safety verdict), /telemetry (every device frame), /truth (ground
truth when an emulator publishes it, with `received_t_s`: when the station got it), /events
(state changes, refusals, Nacks, vetoes in words). Each channel's schema is a real JSON Schema of
its record (station/runtime/log_schemas.py: named fields, units, frames; /estimate and /mocap name
the slices of their state vectors beside the vectors). Beside them the log writes Foxglove's
well-known schemas (station/runtime/foxglove_scene.py: the vehicle's transform, the arena, the
plan, the wind arrows), so Foxglove's 3D and Plot panels show a flight with no set-up.
The real-time and the lockstep shell write the same records (`write_tick`, `mocap_record`); the
reading half (`read_log`, TOPICS) sits in station/common/log_reader.py, below the replay mocap
source that streams a log's /mocap records back (station/mocap/replay.py), and is re-exported here.

Numbers are written to SIGNIFICANT_DIGITS significant digits, times (keys ending `_s`) to the
microsecond: every float32 the device or a mocap system sends reads back exactly, every float64
to 5 parts in 10^9, and the log shrinks by about a quarter (docs/experiments.md, Flight log size).
Records go into zstd-compressed chunks, about fourfold smaller, and a chunk is finished and written
once its oldest record is FLUSH_S old (log time: checked at every write and at every control tick,
`flush_if_due`), so an abort, a crash or a killed process loses at most the last FLUSH_S plus a
tick: a log cut short still reads front to back (`read_log` here, or any streaming MCAP reader);
the summary at the end, which indexed readers want, is written by `close`, which the runtime calls
on every exit path.
Log times are station wall-clock nanoseconds (time.time_ns) so a log lines up with other
recordings of the same day; a lockstep flight passes its simulated clock instead.

A log that cannot be written is found before anything flies: opening it writes and flushes the
header, so a missing or read-only directory or a full disk (`/dev/full` is one) raises
`FlightLogError` there, and the commands refuse to start with its reason. A disk that fills
during the flight must not stop the control loop: the first failed write or flush (ENOSPC or
any OSError) cuts the log there, `failure` says why, and every record after it, and those of the
chunk that could not be written, are dropped and counted in `failures` (the station's "log write
failures" counter); the runtime says so once in its events and refuses to arm again, since a
flight is never flown without the log asked for. The records before the cut read back as from a
killed station's log.

Threads: one writer (the control loop's thread).
"""

from __future__ import annotations

import contextlib
import json
import math
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import CompressionType, Writer

from firmware_protocol.state import EULER, OMEGA_BODY, P_NED, V_BODY
from station.common.log_reader import TOPICS
from station.common.log_reader import read_log as read_log
from station.flight.core import TickOutput
from station.mocap.adapter import MocapSample
from station.params.arena import Arena, paper_arena
from station.params.vehicle import arm_command_wire
from station.runtime import foxglove_scene
from station.runtime.foxglove_scene import FoxgloveView
from station.runtime.log_schemas import record_schemas

FLUSH_S = 0.5
"""A chunk is written once its oldest record is this old: a killed station loses at most this
(plus a tick), well inside the second the station promises; 0.5 s chunks still compress almost
as well as 1 s ones (docs/experiments.md, Flight log size)."""
SIGNIFICANT_DIGITS = 9
"""Enough for any float32 to read back exactly (telemetry, NatNet and the motioncapture library
send float32), and for a float64 to 5 parts in 10^9 (1.5 m to 8 nm): far below any
sensor's noise. The digits beyond, which zstd cannot shrink, were a quarter of the log."""
TIME_DECIMALS = 6
"""Times (keys ending `_s`, seconds since the log's start or a clock's epoch): to the microsecond,
the resolution of the device's and the mocap's clocks."""
CHUNK_BYTES = 4 * 1024 * 1024
"""Far above half a second of records: chunks are cut by time, not size."""

Sink = Callable[[str, bytes, int], None]
"""Called with (topic, JSON bytes, log time ns) for each message the log writes."""


class FlightLogError(OSError):
    """The flight log cannot be written at all (its message says where and why)."""


def channel_schemas() -> dict[str, tuple[str, dict[str, Any]]]:
    """Every channel the log writes: topic → (schema name, JSON Schema)."""
    channels = {topic: (schema["title"], schema) for topic, schema in record_schemas().items()}
    for topic, name in foxglove_scene.SCHEMA_OF.items():
        channels[topic] = (name, foxglove_scene.schema(name))
    return channels


class FlightLog:
    """An open MCAP file with the channels of `channel_schemas`; `write(topic, record)` appends
    one record. Writing never raises once it is open (the module docstring: `failure`,
    `failures`). `sink`, if given, also gets every message (the live Foxglove server)."""

    def __init__(
        self,
        path: str | Path,
        clock_ns: Callable[[], int] = time.time_ns,
        *,
        arena: Arena | None = None,
        sink: Sink | None = None,
    ) -> None:
        self.path = Path(path)
        self._clock_ns = clock_ns
        self._view = FoxgloveView(arena or paper_arena())
        self._sink = sink
        self.counts: Counter[str] = Counter()
        self._pending: Counter[str] = Counter()
        self._chunk_start_ns: int | None = None
        self.failure: str | None = None
        """Why the log was cut (the first failed write or flush), else None."""
        self.failures = 0
        """Writes and flushes that failed or were dropped once the log was cut."""
        self.closed = False
        if set(TOPICS) - set(record_schemas()):
            raise ValueError("every station topic needs its schema")
        try:
            self._file = open(self.path, "wb")  # noqa: SIM115 - closed by close(), on every exit
        except OSError as exc:
            raise FlightLogError(f"the flight log {path} cannot be opened: {_why(exc)}") from None
        try:
            self._writer = Writer(
                self._file, chunk_size=CHUNK_BYTES, compression=CompressionType.ZSTD
            )
            self._writer.start(profile="", library="rgblimp-station")
            self._channels = {}
            for topic, (name, schema) in channel_schemas().items():
                schema_id = self._writer.register_schema(
                    name=name, encoding="jsonschema", data=json.dumps(schema).encode()
                )
                self._channels[topic] = self._writer.register_channel(
                    topic=topic, message_encoding="json", schema_id=schema_id
                )
            self._writer.flush()  # a full disk refuses the header: found before any flight
        except OSError as exc:
            self.closed = True
            with contextlib.suppress(OSError):
                self._file.close()
            raise FlightLogError(f"the flight log {path} cannot be written: {_why(exc)}") from None

    def write(self, topic: str, record: dict[str, Any]) -> None:
        if self.closed:
            return
        now_ns = self._clock_ns()
        self._add_all([(topic, record), *self._view.derive(topic, record, now_ns)], now_ns)

    def write_tick(self, t_s: float, out: TickOutput, t_flight_s: float | None) -> None:
        """The records of one flight-core tick (`tick_records`) and its plan's Foxglove view."""
        for topic, record in tick_records(t_s, out, t_flight_s):
            self.write(topic, record)
        predicted = None if out.control is None else out.control.predicted_x
        if predicted is not None and not self.closed:
            now_ns = self._clock_ns()
            self._add_all(self._view.plan(predicted, now_ns), now_ns)

    def flush_if_due(self) -> None:
        """Write the chunk in progress if its oldest record is FLUSH_S old (each control tick)."""
        if not self.closed and self.failure is None:
            self._flush_if_due(self._clock_ns())

    def flush(self) -> None:
        """Write the chunk in progress now and flush the file."""
        if self.closed or self.failure is not None:
            return
        try:
            self._writer.flush()
        except OSError as exc:
            self._cut(exc)
            return
        self._pending.clear()
        self._chunk_start_ns = None

    def close(self) -> None:
        """Write the summary (unless the log was cut) and close the file (idempotent)."""
        if self.closed:
            return
        try:
            if self.failure is None:
                self._writer.finish()
                self._pending.clear()
            self._file.close()
        except OSError as exc:
            self._cut(exc)
            with contextlib.suppress(OSError):
                self._file.close()  # the chunk in progress is lost; what was written stays
        self.closed = True

    def _add_all(self, messages: list[tuple[str, dict[str, Any]]], now_ns: int) -> None:
        for topic, record in messages:
            if self.failure is not None:
                self.failures += 1
            else:
                self._add(topic, record, now_ns)
        if self.failure is None:
            self._flush_if_due(now_ns)

    def _add(self, topic: str, record: dict[str, Any], now_ns: int) -> None:
        data = json.dumps(rounded(record), separators=(",", ":")).encode()
        try:
            self._writer.add_message(
                self._channels[topic],
                log_time=now_ns,
                data=data,
                publish_time=now_ns,
                sequence=self.counts[topic],
            )
        except OSError as exc:
            self._cut(exc)
            return
        if self._chunk_start_ns is None:
            self._chunk_start_ns = now_ns
        self.counts[topic] += 1
        self._pending[topic] += 1
        if self._sink is not None:
            self._sink(topic, data, now_ns)

    def _flush_if_due(self, now_ns: int) -> None:
        start = self._chunk_start_ns
        if start is not None and not 0 <= now_ns - start < FLUSH_S * 1e9:
            self.flush()

    def _cut(self, exc: OSError) -> None:
        """The log stops here; the records of the chunk that was not written count as lost."""
        self.failures += 1 + self._pending.total()
        self.counts.subtract(self._pending)
        self._pending.clear()
        if self.failure is None:
            self.failure = _why(exc)


def rounded(value: Any, key: str = "") -> Any:
    """`value` JSON-ready as the log writes it, in one walk (`jsonable`'s rules: numpy arrays as
    lists, NaN and infinities as None), its floats rounded: keys ending `_s` to TIME_DECIMALS
    decimals, every other float to SIGNIFICANT_DIGITS significant digits."""
    if hasattr(value, "tolist"):
        value = value.tolist()
    if isinstance(value, float):
        if not math.isfinite(value):
            return None
        if key.endswith("_s"):
            return round(value, TIME_DECIMALS)
        return float(f"{value:.{SIGNIFICANT_DIGITS}g}")
    if isinstance(value, dict):
        return {k: rounded(v, k) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [rounded(v, key) for v in value]
    return value


def _why(exc: OSError) -> str:
    return exc.strerror or str(exc)


def tick_records(
    t_s: float, out: TickOutput, t_flight_s: float | None
) -> list[tuple[str, dict[str, Any]]]:
    """The log records of one flight-core tick: /estimate, /command (what was sent, in the
    wire's units, with the controller's proposal and the supervisor's veto) and /events."""
    records: list[tuple[str, dict[str, Any]]] = [("/events", {"t_s": t_s, "text": text})
                                                  for text in out.events]  # fmt: skip
    est = out.estimate
    if est is not None:
        records.append(("/estimate", {
            "t_s": t_s, "x": est.x, **state_fields(est.x), "wind_ned_mps": est.wind_ned_mps,
            "status": est.stats.status, "solve_time_ms": est.stats.solve_time_ms,
        }))  # fmt: skip
    if out.u is not None:
        command: dict[str, Any] = {"t_s": t_s, "phase": out.phase}
        if t_flight_s is not None:
            command["t_flight_s"] = t_flight_s
        if out.control is not None:
            command.update(
                proposal=out.control.u, veto=out.veto, controller_status=out.control.stats.status
            )
        thrust_gf, dx_mm, dy_mm = arm_command_wire(out.u)
        command.update(thrust_gf=thrust_gf, delta_x_mm=dx_mm, delta_y_mm=dy_mm)
        records.append(("/command", command))
    return records


def mocap_record(t_s: float, sample: MocapSample, pose_ned: Any) -> dict[str, Any]:
    """The /mocap record of one sample received (as given, and as the pose in NED)."""
    return {
        "t_s": t_s,
        "frame_number": sample.frame_number,
        "capture_time_s": sample.capture_time_s,
        "receive_time_s": sample.receive_time_s,
        "position_zup_m": sample.position_zup_m,
        "quaternion_xyzw": sample.quaternion_xyzw,
        "pose_ned": pose_ned,
        **({} if pose_ned is None else {"p_ned_m": pose_ned[P_NED], "euler_rad": pose_ned[EULER]}),
    }


def state_fields(x: Any) -> dict[str, Any]:
    """The named slices of a 12-state vector (firmware_protocol/state.py), as records name them."""
    x = np.asarray(x, dtype=float)
    return {"p_ned_m": x[P_NED], "euler_rad": x[EULER], "v_body_mps": x[V_BODY],
            "omega_body_radps": x[OMEGA_BODY]}  # fmt: skip
