"""Model mismatch: the plant's vehicle perturbed while the station keeps the nominal one.

A mismatch file (or a shipped preset, `station/params/mismatches/*.toml`: `mild`, `severe`) names
numeric parameters of a vehicle file by their dotted keys and scales or shifts them:

    name = "heavy-draggy"          # optional (default: the file's stem)
    [scale]                        # multiply: a number, or one per component of a vector
    "mass.hull_mass_kg" = 1.02
    "aero.drag" = 1.2
    "actuators.mass_rate_limit_mps" = 0.7
    [offset]                       # add, in the parameter's own unit
    "mass.hull_com_m" = [0.0, 0.0, 0.01]

Every key must name a number or a vector of numbers of the vehicle file (unknown keys are
refused, naming the known ones); the perturbed vehicle must still be valid (positive masses,
time constants, ...). `rgblimp campaign --mismatch` flies the plant with `apply(nominal)` and the
station with the nominal parameters.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from station.common.settings import SettingsError, read_toml
from station.params.vehicle import VehicleParams

NONE = "none"


@dataclass(frozen=True)
class Mismatch:
    name: str
    scale: dict[str, tuple[float, ...]]
    offset: dict[str, tuple[float, ...]]

    def apply(self, params: VehicleParams) -> VehicleParams:
        """`params` with every scale and offset applied (its name gains the mismatch's)."""
        result = params
        for key, factors in self.scale.items():
            result = _set(result, key, lambda v, f=factors: _combine(v, f, lambda a, b: a * b))
        for key, deltas in self.offset.items():
            result = _set(result, key, lambda v, d=deltas: _combine(v, d, lambda a, b: a + b))
        return dataclasses.replace(result, name=f"{params.name}+{self.name}")

    def as_dict(self) -> dict[str, Any]:
        return {"name": self.name, "scale": self.scale, "offset": self.offset}


def mismatches_dir() -> Path:
    return Path(str(resources.files("station.params") / "mismatches"))


def presets() -> list[str]:
    return sorted(p.stem for p in mismatches_dir().glob("*.toml"))


def load_mismatch(name_or_path: str, params: VehicleParams) -> Mismatch | None:
    """A preset by name or a file; None for `none`. Checked against `params` (the keys exist, the
    perturbed vehicle is valid); SettingsError naming the file and key otherwise."""
    if name_or_path == NONE:
        return None
    path = Path(name_or_path)
    if path.suffix != ".toml" and not path.exists():
        path = mismatches_dir() / f"{name_or_path}.toml"
        if not path.exists():
            known = ", ".join([NONE, *presets()])
            raise SettingsError(
                f"unknown mismatch {name_or_path!r} (presets: {known}; or give a .toml path)"
            )
    raw = read_toml(path)
    unknown = sorted(set(raw) - {"name", "scale", "offset"})
    if unknown:
        raise SettingsError(f"{path}: unknown key {unknown[0]!r} (known: name, scale, offset)")
    name = raw.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise SettingsError(f"{path}: name must be a non-empty string")
    mismatch = Mismatch(
        name,
        _table(raw.get("scale", {}), params, path, "scale"),
        _table(raw.get("offset", {}), params, path, "offset"),
    )
    try:
        mismatch.apply(params)
    except (SettingsError, ValueError) as exc:
        raise SettingsError(f"{path}: the perturbed vehicle is not valid: {exc}") from None
    return mismatch


def numeric_keys(params: VehicleParams) -> list[str]:
    """Every dotted key a mismatch may name on `params`."""
    keys: list[str] = []

    def walk(obj: Any, prefix: str) -> None:
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            key = f"{prefix}{f.name}"
            if dataclasses.is_dataclass(value):
                walk(value, f"{key}.")
            elif _is_numeric(value):
                keys.append(key)

    walk(params, "")
    return keys


def _is_numeric(value: Any) -> bool:
    if isinstance(value, bool):
        return False
    if isinstance(value, int | float):
        return True
    return (
        isinstance(value, tuple)
        and bool(value)
        and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    )


def _table(
    table: Any, params: VehicleParams, path: Path, label: str
) -> dict[str, tuple[float, ...]]:
    if not isinstance(table, dict):
        raise SettingsError(f"{path}: [{label}] must be a table of dotted keys")
    known = numeric_keys(params)
    out: dict[str, tuple[float, ...]] = {}
    for key, value in table.items():
        if key not in known:
            raise SettingsError(
                f"{path}: [{label}] unknown parameter {key!r} (known: {', '.join(known)})"
            )
        current = _get(params, key)
        width = len(current) if isinstance(current, tuple) else 1
        values = value if isinstance(value, list) else [value]
        if not all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            for v in values
        ):
            raise SettingsError(f"{path}: [{label}] {key!r} must be finite numbers")
        if len(values) not in (1, width):
            raise SettingsError(
                f"{path}: [{label}] {key!r} needs one number or {width}, got {len(values)}"
            )
        out[key] = tuple(float(v) for v in values)
    return out


def _get(obj: Any, key: str) -> Any:
    for part in key.split("."):
        obj = getattr(obj, part)
    return obj


def _set(obj: Any, key: str, change: Any) -> Any:
    head, _, rest = key.partition(".")
    value = getattr(obj, head)
    new = _set(value, rest, change) if rest else change(value)
    return dataclasses.replace(obj, **{head: new})


def _combine(value: Any, operand: tuple[float, ...], op: Any) -> Any:
    if isinstance(value, tuple):
        factors = operand * len(value) if len(operand) == 1 else operand
        return tuple(op(float(v), f) for v, f in zip(value, factors, strict=True))
    return op(float(value), operand[0])
