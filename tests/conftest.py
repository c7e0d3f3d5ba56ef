"""Test-wide options: `--hardware` runs the tests in tests/hardware against a real vehicle.

The suite runs one test at a time or on two workers (pytest-xdist: `-n 2 --dist loadgroup`, as
the README says). On two workers each test file is one xdist group, so a module's fixtures are
built once and its tests run in order on one worker, and the files are of three kinds:

- What only computes (the unit tests, and the integration files in COMPUTES_ONLY: lockstep
  flights, solvers, codecs, the campaign's worker processes) needs no wall clock. Beside a
  real-time flight it takes a core the flight's station, emulator or browser wanted, so where the
  system lets a process raise its priority back (root, as in CI) these tests run at nice 19.
- The files in ONE_AT_A_TIME (software-rendered Chromium, which takes a core a page, the fault
  matrix's mocap-gap checks, station restarts) must not share the machine with any other
  real-time test. They share one group, queued first, and hold the run's real-time lock
  exclusively, file by file: the other worker meanwhile runs what only computes, and waits
  before a real-time file.
- Every other file flies in real time (a station, an emulator, a link) and holds the lock
  shared: two of them may run side by side, never one beside a file of ONE_AT_A_TIME.

The lock is a file lock (`fcntl.flock`) named after the run, held from a file's first test to the
end of its last one (its module fixtures' teardown included).
"""

from __future__ import annotations

import fcntl
import os
import tempfile
from collections.abc import Generator
from pathlib import Path

import pytest

ONE_AT_A_TIME = {
    "test_bench_abort_cli.py", "test_dashboard_bench.py", "test_dashboard_browser.py",
    "test_dashboard_controls.py", "test_dashboard_views.py", "test_fault_matrix.py",
    "test_fly_manual.py", "test_replay_dashboard.py", "test_station_restart.py",
}  # fmt: skip
COMPUTES_ONLY = {
    "test_bench_cli.py", "test_c_codec.py", "test_campaign_cli.py",
    "test_identify_real_flights.py", "test_lockstep.py", "test_performance_bound.py",
    "test_traces.py", "test_track_flight.py", "test_tune_cli.py", "test_validate_real_flights.py",
    "test_wind_map_cli.py", "test_wrong_map.py",
}  # fmt: skip
NICE = 19


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--hardware",
        action="store_true",
        help="run tests marked 'hardware' (needs RGBLIMP_DEVICE_URI and RGBLIMP_KEY_FILE)",
    )


def pytest_configure(config: pytest.Config) -> None:
    # xdist would queue the groups by their number of tests; keep the order set below.
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False


def _kind(item: pytest.Item) -> str:
    """The file's kind: "exclusive", "computes" or "shared" (the module doc)."""
    if item.path.parent.name == "unit":
        return "computes"
    if item.path.name in ONE_AT_A_TIME:
        return "exclusive"
    return "computes" if item.path.name in COMPUTES_ONLY else "shared"


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if hasattr(config, "workerinput"):
        # On two workers: the one-at-a-time files first (one worker takes them while the other
        # computes), then what computes, then the other real-time files; a stable sort keeps
        # each file's own order. One by one, the files keep pytest's order.
        rank = {"exclusive": 0, "computes": 1, "shared": 2}
        items.sort(key=lambda item: rank[_kind(item)])
    for item in items:
        group = "one-at-a-time" if _kind(item) == "exclusive" else item.path.stem
        item.add_marker(pytest.mark.xdist_group(group))
    if config.getoption("--hardware"):
        return
    skip = pytest.mark.skip(reason="needs the real vehicle: run with --hardware")
    for item in items:
        if "hardware" in item.keywords:
            item.add_marker(skip)


class _RealTimeLock:
    """This worker's hold on the run's real-time lock: taken at a file's first test, given back
    after its last (module doc)."""

    def __init__(self, path: Path) -> None:
        self.file = path.open("a")
        self.held_for: Path | None = None

    def enter(self, item: pytest.Item) -> None:
        if self.held_for == item.path:
            return
        self.leave()
        if _kind(item) != "computes":
            exclusive = _kind(item) == "exclusive"
            fcntl.flock(self.file, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
            self.held_for = item.path

    def leave_after(self, item: pytest.Item, nextitem: pytest.Item | None) -> None:
        if nextitem is None or nextitem.path != item.path:
            self.leave()

    def leave(self) -> None:
        if self.held_for is not None:
            fcntl.flock(self.file, fcntl.LOCK_UN)
            self.held_for = None


_lock: _RealTimeLock | None = None


def _worker_lock(config: pytest.Config) -> _RealTimeLock | None:
    global _lock
    workerinput = getattr(config, "workerinput", None)
    if workerinput is None:
        return None
    if _lock is None:
        name = f"rgblimp-tests-{workerinput['testrunuid']}.lock"
        _lock = _RealTimeLock(Path(tempfile.gettempdir()) / name)
    return _lock


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Generator:
    """On two workers: the real-time lock, and nice 19 for what only computes (module doc)."""
    lock = _worker_lock(item.config)
    if lock is None:
        return (yield)
    lock.enter(item)
    nice = _kind(item) == "computes" and os.geteuid() == 0
    before = os.getpriority(os.PRIO_PROCESS, 0)
    if nice:
        os.setpriority(os.PRIO_PROCESS, 0, NICE)
    try:
        return (yield)
    finally:
        if nice:
            os.setpriority(os.PRIO_PROCESS, 0, before)
        lock.leave_after(item, nextitem)
