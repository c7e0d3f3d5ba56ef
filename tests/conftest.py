"""Test-wide options: `--hardware` runs the tests in tests/hardware against a real vehicle.

The README runs the suite on two workers (pytest-xdist, `--dist loadgroup`). Each test file is one
group, so a module's fixtures are built once and its tests run in order on one worker. Files whose
flights or browsers must not share the machine with each other (software-rendered Chromium, the
fault matrix's mocap-gap checks) name the group "one-at-a-time" instead: those run one after
another on one worker, beside the rest.
"""

from __future__ import annotations

import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--hardware",
        action="store_true",
        help="run tests marked 'hardware' (needs RGBLIMP_DEVICE_URI and RGBLIMP_KEY_FILE)",
    )


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.path.stem))
    if config.getoption("--hardware"):
        return
    skip = pytest.mark.skip(reason="needs the real vehicle: run with --hardware")
    for item in items:
        if "hardware" in item.keywords:
            item.add_marker(skip)
