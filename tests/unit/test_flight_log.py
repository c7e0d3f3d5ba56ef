"""The flight log when the disk says no: refused at the start, cut but never raising mid-flight.

`/dev/full` is a real full disk (every write fails with ENOSPC): opening it as the log, or
putting it under an open log's file descriptor, is the kernel's own disk-full, not a mock. A
lockstep flight whose log fills after a few writes flies the same flight as without a log.
"""

from __future__ import annotations

import errno
import os

import numpy as np
import pytest

import station.runtime.flight_log as flight_log
from station.flight.catalogue import make_pair
from station.flight.counters import NAMES
from station.params.vehicle import load_vehicle
from station.runtime.flight_log import FlightLog, FlightLogError, read_log
from station.simulation.lockstep import FlightSettings, run_flight

needs_dev_full = pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")


def test_a_log_in_a_missing_directory_is_refused_when_opened(tmp_path):
    with pytest.raises(FlightLogError, match="cannot be opened: No such file or directory"):
        FlightLog(tmp_path / "absent" / "flight.mcap")


@needs_dev_full
def test_a_log_on_a_full_disk_is_refused_when_opened():
    with pytest.raises(FlightLogError, match="/dev/full cannot be written: No space left"):
        FlightLog("/dev/full")


def _fill_disk_under(log: FlightLog) -> None:
    """From now on every write to the log's file descriptor fails with ENOSPC."""
    full = os.open("/dev/full", os.O_WRONLY)
    try:
        os.dup2(full, log._file.fileno())
    finally:
        os.close(full)


@needs_dev_full
def test_a_disk_that_fills_mid_flight_cuts_the_log_and_nothing_raises(tmp_path):
    path = tmp_path / "flight.mcap"
    log = FlightLog(path)
    for k in range(50):
        log.write("/events", {"t_s": k * 0.025, "text": f"tick {k}"})
    log.flush()
    _fill_disk_under(log)
    for k in range(50, 2000):  # several buffers' worth: the writes themselves must not raise
        log.write("/events", {"t_s": k * 0.025, "text": f"tick {k}" + "x" * 40})
        log.flush()
    log.close()
    assert log.failure == "No space left on device"
    assert log.counts["/events"] < 100, "nothing reached the full disk"
    # Every record dropped is counted, as are the flush and the close that found the disk full.
    assert 2000 <= log.counts["/events"] + log.failures <= 2002
    texts = [r["text"] for r in read_log(path)["/events"]]
    assert texts[:50] == [f"tick {k}" for k in range(50)], "what came before the cut reads back"


class _FullAfter:
    """A file that takes `writes` writes, then fails every later one with ENOSPC."""

    def __init__(self, handle, writes: int) -> None:
        self._handle, self._left = handle, writes

    def write(self, data: bytes) -> int:
        if self._left <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self._left -= 1
        return self._handle.write(data)

    def flush(self) -> None:
        self._handle.flush()

    def tell(self) -> int:
        return self._handle.tell()

    def close(self) -> None:
        self._handle.close()


def test_a_lockstep_flight_whose_log_fills_flies_on_and_counts_the_lost_writes(
    tmp_path, monkeypatch
):
    params = load_vehicle("rgblimp-q")
    settings = FlightSettings(time_limit_s=3.0)

    def fly(log_path=None):
        estimator, controller = make_pair("pid", params)
        estimator.setup()
        controller.setup()
        return run_flight(params, estimator, controller, settings, log_path=log_path)

    unlogged, whole = fly(), fly(tmp_path / "whole.mcap")
    real_open = open
    monkeypatch.setattr(
        flight_log, "open", lambda path, mode: _FullAfter(real_open(path, mode), 12), raising=False
    )
    cut = fly(tmp_path / "cut.mcap")
    monkeypatch.undo()
    assert cut.exit_reason == unlogged.exit_reason == "time-limit"
    np.testing.assert_array_equal(cut.x_true, unlogged.x_true)  # the loop never stopped
    assert cut.log_failure == "No space left on device"
    written = sum(cut.counters["log records"].values())
    every = sum(whole.counters["log records"].values())
    assert 0 < written < every / 2, "the cut fell at the 12th write (a few chunks in)"
    # Every record lost is counted (those of the chunk that failed too), and the failed write.
    assert written + cut.counters["log write failures"] == every + 1
    assert list(cut.counters) == list(NAMES)
    assert whole.counters["log write failures"] == 0 and whole.log_failure is None
    assert 0 < len(read_log(tmp_path / "cut.mcap")["/mocap"]) < cut.counters["mocap frames"]


def test_an_open_log_is_on_disk_up_to_half_a_second_behind_its_last_record(tmp_path):
    """Chunks are cut by the log's clock: what a killed writer leaves is read as far as
    FLUSH_S (plus one record) before its last write, and all of it once closed."""
    clock = {"ns": 1_000_000_000}
    log = FlightLog(tmp_path / "open.mcap", clock_ns=lambda: clock["ns"])
    for k in range(200):  # 5 s at 40 Hz
        clock["ns"] += 25_000_000
        log.write("/events", {"t_s": k * 0.025, "text": f"tick {k}"})
        on_disk = read_log(tmp_path / "open.mcap")["/events"]
        behind_s = k * 0.025 - (on_disk[-1]["t_s"] if on_disk else -0.025)
        assert behind_s <= flight_log.FLUSH_S + 0.025
    assert len(on_disk) < 200, "the last chunk is still in memory: compressed as a whole"
    log.close()
    assert len(read_log(tmp_path / "open.mcap")["/events"]) == 200


def test_numbers_are_logged_to_nine_digits_and_times_to_the_microsecond(tmp_path):
    rng = np.random.default_rng(3)
    float32s = rng.normal(size=200).astype(np.float32)
    float64s = rng.normal(scale=3.0, size=200)
    path = tmp_path / "f.mcap"
    log = FlightLog(path)
    log.write("/events", {"t_s": 23749.572457676, "text": "x"})
    log.write(
        "/truth",
        {"t_s": 1 / 3, "received_t_s": 2 / 3, "wind_ned_mps": float64s.tolist(),
         "output": [float(v) for v in float32s], "thrust_gf": float("nan")},
    )  # fmt: skip
    log.close()
    records = read_log(path)
    assert records["/events"][0]["t_s"] == 23749.572458
    truth = records["/truth"][0]
    assert truth["t_s"] == 0.333333 and truth["received_t_s"] == 0.666667
    # Every float32 (what the device and a mocap system send) reads back exactly ...
    np.testing.assert_array_equal(np.asarray(truth["output"], dtype=np.float32), float32s)
    # ... and a float64 to 5 parts in 10^9 (half the ninth digit), not its last digits.
    back = np.asarray(truth["wind_ned_mps"])
    np.testing.assert_allclose(back, float64s, rtol=5e-9, atol=0)
    assert np.any(back != float64s)
    assert truth["thrust_gf"] is None, "NaN is written as null"


def test_log_size_prints_an_hours_bytes_as_read_and_as_written(tmp_path):
    from station.experiments.log_size import chunk_bytes, log_size, main

    rng = np.random.default_rng(1)
    clock = iter(range(0, 10**10, 10**7))  # 10 ms apart: 3 s of log
    path = tmp_path / "f.mcap"
    log = FlightLog(path, clock_ns=lambda: next(clock))
    for k in range(100):
        log.write("/truth", {"t_s": k / 100, "wind_ned_mps": rng.normal(size=3).tolist()})
        log.write("/events", {"t_s": k / 100, "text": "tick"})
    log.close()
    figures = log_size(str(path))
    assert figures["messages"] >= 200 and figures["span_s"] == pytest.approx(1.99, abs=0.02)
    every = figures["mb_per_hour"]
    assert 0 < every["as_written"] == every["as_read"], "the log was written rounded"
    assert figures["mb_per_hour_without_truth"]["as_read"] < every["as_read"] / 2
    raw = [("/truth", 10**7 * k, {"wind_ned_mps": rng.normal(size=3).tolist()}) for k in range(99)]
    assert 0 < chunk_bytes(raw, as_written=True) < 0.9 * chunk_bytes(raw, as_written=False)
    assert set(figures["topics_mb_per_hour"]) >= {"/truth", "/events"}
    not_a_log = tmp_path / "x.mcap"
    not_a_log.write_text("hello")
    assert main([str(not_a_log)]) == 2
