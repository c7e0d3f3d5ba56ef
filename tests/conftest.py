"""Test-wide options: `--hardware` runs the tests in tests/hardware against a real vehicle."""

from __future__ import annotations

import pytest


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--hardware",
        action="store_true",
        help="run tests marked 'hardware' (needs RGBLIMP_DEVICE_URI and RGBLIMP_KEY_FILE)",
    )


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--hardware"):
        return
    skip = pytest.mark.skip(reason="needs the real vehicle: run with --hardware")
    for item in items:
        if "hardware" in item.keywords:
            item.add_marker(skip)
