"""What the commands that write results share: JSON without NaN, a directory checked before the
work starts."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from station.common.errors import UserError


def finite_or_null(value: Any) -> Any:
    """`value` with every NaN or infinity replaced by None (JSON has neither)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite_or_null(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite_or_null(v) for v in value]
    return value


def writable_dir(path: Path, option: str) -> None:
    """Create `path` if needed and check a file can be written there; UserError naming `option`
    otherwise (before any flight is flown)."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"{option} {path}: cannot create the directory: {exc}") from None
    probe = path / ".rgblimp-write-test"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise UserError(f"{option} {path}: cannot write there: {exc}") from None
