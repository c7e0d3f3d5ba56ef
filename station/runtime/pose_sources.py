"""The station's view of the world outside the device link: the mocap stream and ground truth.

`PoseSources` owns the mocap source the URI names (station/mocap/sources.py: the mocap datagram,
OptiTrack NatNet, the motioncapture library or a recorded flight), feeding the one frame adapter
(station/mocap/adapter.py), and the optional ground-truth link an emulator publishes
(firmware_protocol/truth_wire.py). Every sample received is handed to `write(topic, record)` (the
flight log); `problems` passes on the source's reasons not to fly (a stalled stream, a missing
body). Threads: the links' receive threads only enqueue (the NatNet source has none: the loop
thread reads its sockets; the motioncapture source has one reading its worker's pipe); `read_*`,
`problems` and `close` run on the loop thread.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from comms import Link, open_link
from firmware_protocol import truth_wire
from station.mocap.adapter import MocapInput
from station.mocap.sources import open_mocap
from station.runtime.flight_log import mocap_record
from station.runtime.flight_state import RateBand, RateWindow

TRAIL_POINTS = 800
"""Positions kept for the dashboard's trail: 20 s at the 40 Hz tick."""


def with_mocap_band(bands: tuple[RateBand, ...], nominal_hz: float) -> tuple[RateBand, ...]:
    """The readiness bands with the mocap band centred on the mocap source's nominal rate."""
    return tuple(RateBand.around("mocap", nominal_hz) if b.name == "mocap" else b for b in bands)


class PoseSources:
    def __init__(
        self, mocap_uri: str, truth_uri: str | None, write: Callable[[str, dict[str, Any]], None]
    ) -> None:
        self._write = write
        self.mocap = open_mocap(mocap_uri)
        try:
            self.truth: Link | None = open_link(truth_uri, queue_size=1024) if truth_uri else None
        except BaseException:
            self.mocap.close()
            raise
        self.input = MocapInput()
        self.rate = RateWindow()
        self.trail: deque[tuple[float, float, float]] = deque(maxlen=TRAIL_POINTS)
        self.trail_count = 0
        """Positions ever added to `trail` (it keeps counting once the trail scrolls)."""
        self.frames = 0
        self.truth_state: dict[str, tuple[float, float, float]] | None = None
        self.truth_t_s: float | None = None
        """The station time `truth_state` was received at."""
        self.truth_malformed = 0

    @property
    def mocap_rate_hz(self) -> float:
        """The mocap source's nominal rate: Motive's rate_hz, or the emulator's 60 Hz."""
        return self.mocap.nominal_rate_hz

    def read_mocap(self, t_s: float) -> np.ndarray | None:
        """Every waiting sample into the adapter and the log; the newest pose (NED) or None."""
        pose = None
        for sample in self.mocap.poll():
            pose = self.input.push(sample)
            self.rate.add(sample.receive_time_s)
            self.frames += 1
            self._write("/mocap", mocap_record(t_s, sample, pose))
        if pose is not None:
            self.trail.append((float(pose[0]), float(pose[1]), float(pose[2])))
            self.trail_count += 1
        return pose

    def problems(self, t_s: float) -> list[str]:
        """The mocap source's own reasons not to fly (a stalled stream, a missing body: see
        `MocapSource.problems`); `t_s` on the monotonic clock the samples are stamped with."""
        return self.mocap.problems(t_s)

    def read_truth(self, t_s: float) -> None:
        """Every waiting ground-truth record into the log, stamped `received_t_s` (the station's
        clock, as the other records' `t_s`; the record's own `t_s` is the emulator's)."""
        if self.truth is None:
            return
        while (data := self.truth.recv(timeout=0)) is not None:
            try:
                record = truth_wire.decode(data)
                self.truth_state = {
                    "p_ned_m": _vec3(record["p_ned_m"]),
                    "wind_ned_mps": _vec3(record["wind_ned_mps"]),
                }
                self.truth_t_s = t_s
            except (ValueError, KeyError, TypeError):
                self.truth_malformed += 1
                continue
            self._write("/truth", {**record, "received_t_s": t_s})

    def counters(self) -> dict[str, int]:
        return {
            "mocap frames": self.frames,
            "mocap missed": self.input.frames_missed,
            "mocap malformed": self.mocap.malformed,
            "mocap untracked": self.mocap.untracked,
            "mocap stalls": int(getattr(self.mocap, "stalls", 0)),
            "truth malformed": self.truth_malformed,
        }

    def close(self) -> None:
        self.mocap.close()
        if self.truth is not None:
            self.truth.close()


def _vec3(values: Any) -> tuple[float, float, float]:
    """The three numbers of a truth record's vector (ValueError for another count)."""
    x, y, z = values
    return (float(x), float(y), float(z))
