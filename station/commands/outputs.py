"""What the commands that write results share: a directory checked before the work starts."""

from __future__ import annotations

from pathlib import Path

from station.common.errors import UserError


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
