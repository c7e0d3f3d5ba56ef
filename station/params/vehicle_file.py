"""Writing a vehicle file: a `VehicleParams` back into the TOML that `load_vehicle` reads.

The station's own tools write vehicle files (`rgblimp identify` writes the identified vehicle):
the same tables and keys as the shipped `station/params/vehicles/*.toml`, every value written
out (none left to a default), with a comment beside each value that says where it came from.
Floats are written with `repr`, which round-trips exactly.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from station.common.errors import UserError
from station.params.vehicle import VehicleParams

_TABLES = ("environment", "mass", "aero", "limits", "arm", "gondola", "actuators", "battery")


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(float(value))
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)  # a TOML basic string
    if isinstance(value, tuple | list):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} to a vehicle file")


def vehicle_toml(
    params: VehicleParams, header: tuple[str, ...] = (), notes: dict[str, str] | None = None
) -> str:
    """The TOML text of `params`; `header` lines become leading comments, `notes` maps a dotted
    key ("aero.drag") to the comment written beside it."""
    notes = notes or {}
    lines = [f"# {line}".rstrip() for line in header]
    lines += [f"name = {_value(params.name)}", f"description = {_value(params.description)}"]
    for table in _TABLES:
        section = getattr(params, table)
        if section is None:
            continue
        lines += ["", f"[{table}]"]
        for field in dataclasses.fields(section):
            key = f"{table}.{field.name}"
            text = f"{field.name} = {_value(getattr(section, field.name))}"
            lines.append(f"{text}  # {notes[key]}" if key in notes else text)
    return "\n".join(lines) + "\n"


def write_vehicle(
    params: VehicleParams,
    path: str | Path,
    header: tuple[str, ...] = (),
    notes: dict[str, str] | None = None,
) -> Path:
    """Write the vehicle file; a path that cannot be written is a UserError saying why."""
    path = Path(path)
    if path.suffix != ".toml":
        raise UserError(f"{path}: a vehicle file must end in .toml (--vehicle reads it by that)")
    if path.is_dir():
        raise UserError(f"{path}: is a directory; expected a .toml file to write")
    try:
        path.write_text(vehicle_toml(params, header, notes), encoding="utf-8")
    except OSError as exc:
        raise UserError(f"{path}: cannot write the vehicle file: {exc.strerror or exc}") from None
    return path
