"""Test-wide options: `--hardware` runs the tests in tests/hardware against a real vehicle.

The README runs the suite on two workers (pytest-xdist, `--dist loadgroup`). Each test file is one
group, so a module's fixtures are built once and its tests run in order on one worker. The files
in ONE_AT_A_TIME, whose flights or browsers must not share the machine with each other
(software-rendered Chromium, the fault matrix's mocap-gap checks), share one group instead: they
run one after another on one worker, beside the rest.

What only computes (the unit tests, and the integration files in COMPUTES_ONLY: lockstep flights,
solvers, codecs, the campaign's worker processes) needs no wall clock, but beside a real-time
flight it takes a core the flight's station, emulator or browser wanted. On two workers, where
the system lets a process raise its priority back (root, as in CI), those tests run at nice 19:
the real-time tests get the CPU first, the computing ones what is left.
"""

from __future__ import annotations

import os
from collections.abc import Generator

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
}  # fmt: skip
NICE = 19


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--hardware",
        action="store_true",
        help="run tests marked 'hardware' (needs RGBLIMP_DEVICE_URI and RGBLIMP_KEY_FILE)",
    )


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        group = "one-at-a-time" if item.path.name in ONE_AT_A_TIME else item.path.stem
        item.add_marker(pytest.mark.xdist_group(group))
    if config.getoption("--hardware"):
        return
    skip = pytest.mark.skip(reason="needs the real vehicle: run with --hardware")
    for item in items:
        if "hardware" in item.keywords:
            item.add_marker(skip)


def _computes_only(item: pytest.Item) -> bool:
    return item.path.parent.name == "unit" or item.path.name in COMPUTES_ONLY


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Generator:
    """A computing test on a two-worker run yields the CPU to the real-time ones (module doc)."""
    if not (os.environ.get("PYTEST_XDIST_WORKER") and os.geteuid() == 0 and _computes_only(item)):
        return (yield)
    before = os.getpriority(os.PRIO_PROCESS, 0)
    os.setpriority(os.PRIO_PROCESS, 0, NICE)
    try:
        return (yield)
    finally:
        os.setpriority(os.PRIO_PROCESS, 0, before)
