"""Per-vehicle pre-shared keys: 32 random bytes stored as 64 hex digits in a text file.

The key file, as `rgblimp keygen FILE` writes it (`write_key`), is two lines of ASCII, mode 0600:

    # RGBlimp protocol key (HMAC-SHA256, per vehicle). Keep it secret.
    3f9c...(64 lowercase hex digits in all)...e1

`load_key` reads more than that: every `#` starts a comment to the end of its line, whitespace
and blank lines are ignored, and the digits may be split over lines or be uppercase; what remains
must be exactly 64 hex digits (32 bytes). The same text on a stream (`read_key`: the emulator's
`--key -`) ends at the line that completes the 64 digits, so a parent process can write the key
to a child's stdin and keep the pipe open.

A key file that the group or others may read or write (any bit of mode 0o077) is refused on POSIX
systems, with the fix (`chmod 600 FILE`): anyone who can read the key can sign frames the vehicle
obeys, and anyone who can write it can lock the station out. Nothing here puts the key or its
digits in a message or a repr; errors name the file and what is wrong with it, never its content.
"""

from __future__ import annotations

import os
import secrets
import stat
from collections.abc import Iterable
from pathlib import Path
from typing import IO

from firmware_protocol.schema import KEY_BYTES

HEADER = "# RGBlimp protocol key (HMAC-SHA256, per vehicle). Keep it secret."
_DIGITS = 2 * KEY_BYTES


class KeyFileError(ValueError):
    """A key file that is missing, unreadable, open to others or not 64 hex digits (the message
    names the file and the fix, never the key)."""


def generate_key() -> bytes:
    return secrets.token_bytes(KEY_BYTES)


def key_file_text(key: bytes) -> str:
    """The key file's text for `key`: the comment line, then the 64 hex digits."""
    if len(key) != KEY_BYTES:
        raise ValueError(f"a protocol key is {KEY_BYTES} bytes, got {len(key)}")
    return f"{HEADER}\n{key.hex()}\n"


def load_key(path: str | os.PathLike[str]) -> bytes:
    """The key in `path` (see the module docstring for the format and the mode it needs)."""
    path = Path(path)
    try:
        with open(path, "rb") as handle:
            _check_private(path, os.fstat(handle.fileno()).st_mode)
            data = handle.read()
    except FileNotFoundError:
        raise KeyFileError(f"key file {path} does not exist (create one with `rgblimp keygen`)")  # noqa: B904
    except OSError as exc:
        raise KeyFileError(f"key file {path} cannot be read: {exc.strerror or exc}") from None
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError:
        raise KeyFileError(f"key file {path} is not ASCII text") from None
    return _parse(text.splitlines(), f"key file {path}")


def read_key(stream: IO[str], where: str = "the key on standard input") -> bytes:
    """The key from a stream in the key file's format, read up to the line that completes it
    (not to the end of the stream)."""
    lines: list[str] = []
    count = 0
    while count < _DIGITS:
        line = stream.readline()
        if not line:
            break
        lines.append(line)
        count += len(_digits([line]))
    return _parse(lines, where)


def write_key(path: str | os.PathLike[str], key: bytes, *, overwrite: bool = False) -> None:
    """Write `key` as hex, readable by the owner only; refuses to replace a file unless asked."""
    path = Path(path)
    text = key_file_text(key)
    flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if overwrite else os.O_EXCL)
    try:
        fd = os.open(path, flags, 0o600)
    except FileExistsError:
        raise KeyFileError(f"key file {path} already exists (pass --force to replace it)") from None
    except OSError as exc:
        raise KeyFileError(f"key file {path} cannot be written: {exc}") from None
    if overwrite:
        os.fchmod(fd, 0o600)  # O_CREAT's mode applies only to a new file
    with os.fdopen(fd, "w", encoding="ascii") as handle:
        handle.write(text)


def _check_private(path: Path, mode: int) -> None:
    if os.name != "posix" or not stat.S_ISREG(mode) or not mode & 0o077:
        return
    shown = f"{stat.filemode(mode)[1:]}, {mode & 0o777:o}"
    raise KeyFileError(
        f"key file {path} is open to other users (mode {shown}): anyone who reads it can"
        f" command the vehicle; make it yours alone with `chmod 600 {path}`"
    )


def _digits(lines: Iterable[str]) -> str:
    return "".join("".join(line.split("#", 1)[0] for line in lines).split())


def _parse(lines: list[str], where: str) -> bytes:
    digits = _digits(lines)
    try:
        key = bytes.fromhex(digits)
    except ValueError:
        raise KeyFileError(f"{where} must hold {_DIGITS} hex digits, found non-hex text") from None
    if len(key) != KEY_BYTES:
        raise KeyFileError(
            f"{where} holds {len(key)} bytes ({len(digits)} hex digits), "
            f"expected {KEY_BYTES} bytes ({_DIGITS} hex digits)"
        )
    return key
