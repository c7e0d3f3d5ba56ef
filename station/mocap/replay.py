"""A recorded flight as a mocap source: `replay://FILE[?speed=1][&loop=0][&rate_hz=60]`.

FILE is either
- an MCAP flight log the station wrote (station/runtime/flight_log.py; `rgblimp station --log`,
  `rgblimp fly --log`): its /mocap records, every pose as it was received, at the intervals they
  were received (their `receive_time_s`), frame numbers as logged; or
- a CSV flight of the shared dataset's format (station/common/flight_csv.py): the state columns
  p_1..p_3 (NED position, m) and e_1..e_3 (φ, θ, ψ, rad, ZYX: NED with a forward-right-down body)
  of each line, at the data's 60 Hz (`rate_hz` to say otherwise), frame numbers the line's index.
  The adapter's `zup_from_pose_ned` gives each the z-up sample every source hands out, and the
  station's `MocapInput` makes the same NED pose of it again.

Options: speed (default 1: the original rate; 2 streams twice as fast; 0 < speed <= 100),
loop (0, default: the stream ends after the last record; 1: it starts again, frame numbers going
on), rate_hz (CSV only).

Samples are handed out on the station's clock: the first `poll` starts the replay, and each
record is handed out once its time has come, stamped with that time, so readiness and the
estimator see the original rate and its gaps. After the last record (without loop) `finished` is
True and `problems` says the replay is over. No thread, no socket: `poll` does it all.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import parse_qsl

import numpy as np

from firmware_protocol.units import arm_si_from_wire
from station.common.errors import UserError
from station.common.flight_csv import SAMPLE_RATE_HZ, load_flight
from station.common.log_reader import read_log
from station.mocap.adapter import MocapSample, zup_from_pose_ned
from station.mocap.base import PollingSource

SCHEME = "replay"
_OPTIONS = {"speed", "loop", "rate_hz"}


@dataclass(frozen=True)
class ReplayOptions:
    path: Path
    speed: float
    loop: bool
    rate_hz: float


@dataclass(frozen=True)
class Recording:
    """Poses as recorded: times from the first (s), frame numbers, z-up positions, quaternions."""

    times_s: np.ndarray
    frames: np.ndarray
    positions_zup_m: np.ndarray
    quaternions_xyzw: np.ndarray
    inputs_si: np.ndarray | None = None
    """(n, 3) what acted at each pose, SI, when the recording has it: a CSV's recorded thrusts and
    gondola x (F_left_n, F_right_n, gondola_x_m); a log's applied output from its /telemetry
    (F, δx, δy), else what its /command records sent."""
    input_layout: str | None = None
    """"gondola" (the original RGBlimp's inputs) or "arm" (the continuum arm's), with inputs_si."""

    @property
    def rate_hz(self) -> float:
        """The recording's rate: one over the median interval."""
        steps = np.diff(self.times_s)
        steps = steps[steps > 0]
        return float(1.0 / np.median(steps)) if len(steps) else SAMPLE_RATE_HZ


def parse_replay_uri(uri: str) -> ReplayOptions:
    """The options of a replay:// URI; UserError naming the URI and what was expected."""
    if not uri.startswith(f"{SCHEME}://"):
        raise UserError(f"--mocap {uri}: expected replay://FILE (.mcap or .csv)")
    rest = uri[len(SCHEME) + 3 :]
    path_text, _, query_text = rest.partition("?")
    if not path_text:
        raise UserError(f"--mocap {uri}: expected replay://FILE (.mcap or .csv)")
    query = dict(parse_qsl(query_text, keep_blank_values=True))
    unknown = set(query) - _OPTIONS
    if unknown:
        raise UserError(
            f"--mocap {uri}: unknown option {sorted(unknown)}; known {sorted(_OPTIONS)}"
        )
    path = Path(path_text)
    if path.suffix.lower() not in (".mcap", ".csv"):
        raise UserError(
            f"--mocap {uri}: {path} is neither an MCAP flight log (.mcap) nor a flight CSV (.csv)"
        )
    loop = query.get("loop", "0")
    if loop not in ("0", "1"):
        raise UserError(f"--mocap {uri}: loop={loop!r}, expected 0 or 1")
    values = {}
    for key, default, high in (("speed", 1.0, 100.0), ("rate_hz", SAMPLE_RATE_HZ, 1000.0)):
        text = query.get(key, str(default))
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not 0 < value <= high:
            raise UserError(f"--mocap {uri}: {key}={text!r}, expected a number in (0, {high:g}]")
        values[key] = value
    if "rate_hz" in query and path.suffix.lower() != ".csv":
        raise UserError(f"--mocap {uri}: rate_hz is for a CSV; a log has its own times")
    return ReplayOptions(path, values["speed"], loop == "1", values["rate_hz"])


def load_recording(path: Path, csv_rate_hz: float = SAMPLE_RATE_HZ) -> Recording:
    """The poses of a flight log's /mocap records or of a flight CSV (module docstring)."""
    if not path.is_file():
        raise UserError(f"replay: {path}: no such file")
    if path.suffix.lower() == ".csv":
        flight = load_flight(path)
        pairs = [zup_from_pose_ned(state[:6]) for state in flight.states]
        n = len(pairs)
        return Recording(
            times_s=np.arange(n) / csv_rate_hz,
            frames=np.arange(n),
            positions_zup_m=np.array([p for p, _ in pairs]),
            quaternions_xyzw=np.array([q for _, q in pairs]),
            inputs_si=np.asarray(flight.inputs, dtype=float),
            input_layout="gondola",
        )
    try:
        log = read_log(path)
    except (OSError, ValueError) as exc:
        raise UserError(f"replay: {path}: cannot read the flight log: {exc}") from None
    records = log["/mocap"]
    rows, logged_t = [], []
    for record in records:
        try:
            values = [float(record["receive_time_s"]), float(record["frame_number"])]
            values += [float(v) for v in record["position_zup_m"]]
            values += [float(v) for v in record["quaternion_xyzw"]]
        except (KeyError, TypeError, ValueError):
            continue  # a record without a finite pose (logged as null) is not replayed
        if len(values) == 9 and all(math.isfinite(v) for v in values):
            rows.append(values)
            with contextlib.suppress(KeyError, TypeError, ValueError):
                logged_t.append(float(record["t_s"]))  # when the station logged it
    if len(rows) < 2:
        raise UserError(
            f"replay: {path}: {len(rows)} /mocap records with a pose; expected a flight log"
            " the station wrote (rgblimp station --log, rgblimp fly --log)"
        )
    table = np.array(rows)
    inputs = _logged_inputs(log, np.array(logged_t)) if len(logged_t) == len(rows) else None
    return Recording(
        times_s=table[:, 0] - table[0, 0],
        frames=table[:, 1].astype(int),
        positions_zup_m=table[:, 2:5],
        quaternions_xyzw=table[:, 5:9],
        inputs_si=inputs,
        input_layout=None if inputs is None else "arm",
    )


def _logged_inputs(log: dict[str, list[dict]], at_t_s: np.ndarray) -> np.ndarray | None:
    """What acted at each time (the log's clock): the device's applied output (/telemetry), else
    the commands sent (/command), held from one record to the next; None if the log has neither."""
    source = [r for r in log.get("/telemetry", []) if r.get("type") == "Telemetry"]
    if not source:
        source = log.get("/command", [])
    try:
        t = np.array([float(r["t_s"]) for r in source])
        u = np.array([arm_si_from_wire(r["thrust_gf"], r["delta_x_mm"], r["delta_y_mm"])
                      for r in source], dtype=float)  # fmt: skip
    except (KeyError, TypeError, ValueError):
        return None
    if len(t) == 0:
        return None
    index = np.searchsorted(t, at_t_s, side="right") - 1
    held = u[np.clip(index, 0, None)]
    held[index < 0] = 0.0  # before the first report: nothing acted
    return held


class ReplayStream(PollingSource):
    """The poses of a recorded flight, handed out at their original rate (a `MocapSource`)."""

    def __init__(self, uri: str, *, clock: Callable[[], float] = time.monotonic) -> None:
        self.options = parse_replay_uri(uri)
        self.uri = uri
        self.recording = load_recording(self.options.path, self.options.rate_hz)
        self._clock = clock
        self.malformed = 0
        self.untracked = 0
        self._t0: float | None = None
        self._next = 0
        self._last: int | None = None
        self._lap = 0
        rec = self.recording
        self.duration_s = float(rec.times_s[-1]) + 1.0 / rec.rate_hz
        """One pass, at the original rate (one interval after the last record, then a loop)."""
        self._frames_per_lap = int(rec.frames[-1] - rec.frames[0]) + 1

    @property
    def nominal_rate_hz(self) -> float:
        return self.recording.rate_hz * self.options.speed

    @property
    def finished(self) -> bool:
        """Every record handed out and no loop."""
        return not self.options.loop and self._next >= len(self.recording.times_s)

    def read(self, timeout: float | None = 0.0) -> MocapSample | None:
        """The next record whose time has come (waiting up to `timeout` s for it), else None."""
        now = self._clock()
        if self._t0 is None:
            self._t0 = now
        rec, speed = self.recording, self.options.speed
        if self._next >= len(rec.times_s):
            if not self.options.loop:
                return None
            self._next = 0
            self._lap += 1
        due = self._t0 + (self._lap * self.duration_s + float(rec.times_s[self._next])) / speed
        if due > now:
            wait = due - now
            if timeout is not None and wait > timeout:
                return None
            time.sleep(wait)
        k = self._next
        self._next += 1
        self._last = k
        p, q = rec.positions_zup_m[k], rec.quaternions_xyzw[k]
        return MocapSample(
            frame_number=int(rec.frames[k]) + self._lap * self._frames_per_lap,
            capture_time_s=float(rec.times_s[k]) + self._lap * self.duration_s,
            receive_time_s=due,
            position_zup_m=(float(p[0]), float(p[1]), float(p[2])),
            quaternion_xyzw=(float(q[0]), float(q[1]), float(q[2]), float(q[3])),
        )

    @property
    def known_input_si(self) -> np.ndarray | None:
        """What acted at the pose handed out last (`Recording.inputs_si`), None if unknown."""
        rec = self.recording
        if rec.inputs_si is None or self._last is None:
            return None
        return rec.inputs_si[self._last].copy()

    def problems(self, t_s: float) -> list[str]:
        if self.finished:
            return [f"mocap: the replay of {self.options.path.name} is over"]
        return []

    def close(self) -> None:
        """Nothing to release (the file was read whole)."""
