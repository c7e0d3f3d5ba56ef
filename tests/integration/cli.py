"""`rgblimp` run as a user runs it: a subprocess of this Python, from the checkout's root."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def rgblimp(
    *args: str, timeout: float = 300.0, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess:
    """`rgblimp ARGS...`, its output captured as text; `env` replaces the environment."""
    return subprocess.run(
        [sys.executable, "-m", "station.cli", *args],
        capture_output=True, text=True, timeout=timeout, cwd=ROOT, env=env,
    )  # fmt: skip
