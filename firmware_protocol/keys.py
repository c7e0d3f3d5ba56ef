"""Per-vehicle pre-shared keys: 32 random bytes stored as 64 hex digits in a text file."""

from __future__ import annotations

import os
import secrets
from pathlib import Path

from firmware_protocol.schema import KEY_BYTES


class KeyFileError(ValueError):
    """A key file that is missing, unreadable or not 64 hex digits (the message names the file)."""


def generate_key() -> bytes:
    return secrets.token_bytes(KEY_BYTES)


def load_key(path: str | os.PathLike[str]) -> bytes:
    """The key in `path`: 64 hex digits (whitespace and '#' comment lines ignored)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="ascii")
    except FileNotFoundError:
        raise KeyFileError(f"key file {path} does not exist (create one with `rgblimp keygen`)")  # noqa: B904
    except (OSError, UnicodeDecodeError) as exc:
        raise KeyFileError(f"key file {path} cannot be read as ASCII text: {exc}") from None
    lines = [line.split("#", 1)[0] for line in text.splitlines()]
    digits = "".join("".join(lines).split())
    try:
        key = bytes.fromhex(digits)
    except ValueError:
        raise KeyFileError(
            f"key file {path} must hold {2 * KEY_BYTES} hex digits, found non-hex text"
        ) from None
    if len(key) != KEY_BYTES:
        raise KeyFileError(
            f"key file {path} holds {len(key)} bytes ({len(digits)} hex digits), "
            f"expected {KEY_BYTES} bytes ({2 * KEY_BYTES} hex digits)"
        )
    return key


def write_key(path: str | os.PathLike[str], key: bytes, *, overwrite: bool = False) -> None:
    """Write `key` as hex, readable by the owner only; refuses to replace a file unless asked."""
    path = Path(path)
    if len(key) != KEY_BYTES:
        raise ValueError(f"a protocol key is {KEY_BYTES} bytes, got {len(key)}")
    flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if overwrite else os.O_EXCL)
    try:
        fd = os.open(path, flags, 0o600)
    except FileExistsError:
        raise KeyFileError(f"key file {path} already exists (pass --force to replace it)") from None
    except OSError as exc:
        raise KeyFileError(f"key file {path} cannot be written: {exc}") from None
    with os.fdopen(fd, "w", encoding="ascii") as handle:
        handle.write("# RGBlimp protocol key (HMAC-SHA256, per vehicle). Keep it secret.\n")
        handle.write(key.hex() + "\n")
