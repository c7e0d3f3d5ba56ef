"""The packages pass mypy, as DESIGN.md's code habits ask ("type hints on public functions checked
by a type checker in CI"), with the configuration in pyproject.toml ([tool.mypy]).

mypy keeps its cache in the repository's .mypy_cache (git-ignored): a cold run over the packages
takes about 10 s, a warm one about 1 s.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("station", "comms", "firmware_protocol", "sim_device", "ui")


def test_mypy_passes():
    result = subprocess.run(
        [sys.executable, "-m", "mypy", *PACKAGES],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stdout + result.stderr
