"""The flight log: every sample of a real-time flight, written as it happens, in MCAP.

MCAP (mcap.dev; Foxglove and the `mcap` Python package read it) with one JSON-encoded channel per
kind of record: /mocap (every pose received), /estimate, /command (every setpoint sent, with the
controller's proposal and the safety verdict), /telemetry (every device frame), /truth (ground
truth when an emulator publishes it, with `received_t_s`: when the station got it), /events
(state changes, refusals, Nacks, vetoes in words).
The real-time and the lockstep shell write the same records (`tick_records`, `mocap_record`); the
reading half (`read_log`, TOPICS) sits in station/common/log_reader.py, below the replay mocap
source that streams a log's /mocap records back (station/mocap/replay.py), and is re-exported here.

Chunking is off and the file is flushed after every control tick (`flush`), so an abort, a
crash or a killed process loses at most the records of the current tick: a log cut short still
reads front to back (`read_log` here, or any streaming MCAP reader); the summary at the end,
which indexed readers want, is written by `close`, which the runtime calls on every exit path.
Log times are station wall-clock nanoseconds (time.time_ns) so a log lines up with other
recordings of the same day; a lockstep flight passes its simulated clock instead.

A log that cannot be written is found before anything flies: opening it writes and flushes the
header, so a missing or read-only directory or a full disk (`/dev/full` is one) raises
`FlightLogError` there, and the commands refuse to start with its reason. A disk that fills
during the flight must not stop the control loop: the first failed write or flush (ENOSPC or
any OSError) cuts the log there, `failure` says why, and every record after it is dropped and
counted in `failures` (the station's "log write failures" counter); the runtime says so once in
its events and refuses to arm again, since a flight is never flown without the log asked for.
The records before the cut read back as from a killed station's log.

Threads: one writer (the control loop's thread).
"""

from __future__ import annotations

import contextlib
import json
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from mcap.writer import Writer

from station.common.jsonable import jsonable
from station.common.log_reader import TOPICS
from station.common.log_reader import read_log as read_log
from station.flight.core import TickOutput
from station.mocap.adapter import MocapSample
from station.params.vehicle import arm_command_wire


class FlightLogError(OSError):
    """The flight log cannot be written at all (its message says where and why)."""


class FlightLog:
    """An open MCAP file with the channels of TOPICS; `write(topic, record)` appends one record.
    Writing never raises once it is open (the module docstring: `failure`, `failures`)."""

    def __init__(self, path: str | Path, clock_ns: Callable[[], int] = time.time_ns) -> None:
        self.path = Path(path)
        self._clock_ns = clock_ns
        self.counts: Counter[str] = Counter()
        self.failure: str | None = None
        """Why the log was cut (the first failed write or flush), else None."""
        self.failures = 0
        """Writes and flushes that failed or were dropped once the log was cut."""
        self.closed = False
        try:
            self._file = open(self.path, "wb")  # noqa: SIM115 - closed by close(), on every exit
        except OSError as exc:
            raise FlightLogError(f"the flight log {path} cannot be opened: {_why(exc)}") from None
        try:
            self._writer = Writer(self._file, use_chunking=False)
            self._writer.start(profile="", library="rgblimp-station")
            schema = self._writer.register_schema(name="json", encoding="jsonschema", data=b"{}")
            self._channels = {
                topic: self._writer.register_channel(
                    topic=topic, message_encoding="json", schema_id=schema
                )
                for topic in TOPICS
            }
            self._file.flush()  # a full disk refuses the header: found before any flight
        except OSError as exc:
            self.closed = True
            with contextlib.suppress(OSError):
                self._file.close()
            raise FlightLogError(f"the flight log {path} cannot be written: {_why(exc)}") from None

    def write(self, topic: str, record: dict[str, Any]) -> None:
        if self.closed:
            return
        if self.failure is not None:
            self.failures += 1
            return
        now_ns = self._clock_ns()
        data = json.dumps(jsonable(record), separators=(",", ":")).encode()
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
        self.counts[topic] += 1

    def flush(self) -> None:
        if self.closed or self.failure is not None:
            return
        try:
            self._file.flush()
        except OSError as exc:
            self._cut(exc)

    def close(self) -> None:
        """Write the summary (unless the log was cut) and close the file (idempotent)."""
        if self.closed:
            return
        self.closed = True
        try:
            if self.failure is None:
                self._writer.finish()
            self._file.close()
        except OSError as exc:
            self._cut(exc)
            with contextlib.suppress(OSError):
                self._file.close()  # the buffered tail is lost; what was flushed stays readable

    def _cut(self, exc: OSError) -> None:
        self.failures += 1
        if self.failure is None:
            self.failure = _why(exc)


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
            "t_s": t_s, "x": est.x, "wind_ned_mps": est.wind_ned_mps,
            "status": est.stats.status, "solve_time_ms": est.stats.solve_time_ms,
        }))  # fmt: skip
    if out.u is not None:
        command: dict[str, Any] = {"t_s": t_s, "phase": out.phase}
        if t_flight_s is not None:
            command["t_flight_s"] = t_flight_s
        if out.control is not None:
            command.update(proposal=out.control.u, veto=out.veto)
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
    }
