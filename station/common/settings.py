"""Strict loading of frozen dataclasses from TOML.

Every settings object in the station is a frozen dataclass. `load_toml` reads a file into one,
rejecting unknown keys, missing keys and values of the wrong type or shape, and names the file and
the dotted key in the message so the user can find the typo.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from station.common.errors import UserError

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

T = TypeVar("T", bound="DataclassInstance")


class SettingsError(UserError):
    """A settings file or table that does not match its dataclass."""


def read_toml(path: str | Path) -> dict[str, Any]:
    """The tables of a TOML file; `SettingsError` naming the file when it cannot be read."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SettingsError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SettingsError(f"{path}: cannot read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise SettingsError(f"{path}: not valid TOML: {exc}") from None


def load_toml(cls: type[T], path: str | Path) -> T:
    """Read `path` and build `cls` from it; every problem raises `SettingsError` naming the key."""
    return from_mapping(cls, read_toml(path), source=str(path))


def from_mapping(cls: type[T], data: Any, source: str = "<settings>", prefix: str = "") -> T:
    """Build dataclass `cls` from a nested mapping, strictly."""
    where = f"{source}: [{prefix}]" if prefix else f"{source}:"
    if not isinstance(data, dict):
        raise SettingsError(f"{where} expected a table, got {_describe(data)}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        known = ", ".join(sorted(fields))
        raise SettingsError(
            f"{where} unknown key {_dotted(prefix, unknown[0])!r} (known keys: {known})"
        )
    values = {}
    for name, field in fields.items():
        key = _dotted(prefix, name)
        if name not in data:
            if (
                field.default is not dataclasses.MISSING
                or field.default_factory is not dataclasses.MISSING
            ):
                continue
            raise SettingsError(f"{source}: missing key {key!r}")
        values[name] = _convert(hints[name], data[name], source, key)
    try:
        return cls(**values)
    except SettingsError as exc:
        raise SettingsError(f"{source}: {exc}") from None


def _convert(hint: Any, value: Any, source: str, key: str) -> Any:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        return from_mapping(hint, value, source, key)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        options = [a for a in args if a is not type(None)]
        errors = []
        for option in options:
            try:
                return _convert(option, value, source, key)
            except SettingsError as exc:
                errors.append(str(exc))
        raise SettingsError(errors[0])
    if origin is typing.Literal:
        if value not in args:
            raise SettingsError(f"{source}: key {key!r} must be one of {list(args)}, got {value!r}")
        return value
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise SettingsError(f"{source}: key {key!r} expected a list, got {_describe(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, source, f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise SettingsError(
                f"{source}: key {key!r} expected a list of {len(args)} values, got {len(value)}"
            )
        return tuple(
            _convert(a, v, source, f"{key}[{i}]")
            for i, (a, v) in enumerate(zip(args, value, strict=True))
        )
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise SettingsError(f"{source}: key {key!r} expected a number, got {_describe(value)}")
        if not math.isfinite(value):
            raise SettingsError(f"{source}: key {key!r} must be finite, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise SettingsError(
                f"{source}: key {key!r} expected a whole number, got {_describe(value)}"
            )
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise SettingsError(
                f"{source}: key {key!r} expected true or false, got {_describe(value)}"
            )
        return value
    if hint is str:
        if not isinstance(value, str):
            raise SettingsError(f"{source}: key {key!r} expected a string, got {_describe(value)}")
        return value
    raise TypeError(f"settings type {hint!r} for {key} is not supported")


def _dotted(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name


def _describe(value: Any) -> str:
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    return f"{type(value).__name__} {value!r}"
