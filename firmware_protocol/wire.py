"""How a message's fields become bytes: field declarations, the `message` decorator, the registry.

A message is a frozen dataclass whose fields are declared with the helpers below (`f32()`,
`u16()`, `enum_u8(DeviceState)`, `array_u16(n)`...). The helper records the struct format code in
the field's metadata, so the field list *is* the binary layout (little-endian, packed, in
declaration order). The codec, the C generator and the golden vectors all read `MessageSpec`.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import operator
import struct
from collections.abc import Callable
from typing import Any, TypeVar, dataclass_transform

# struct code -> (C type, printable type name used in the schema text)
C_TYPES = {
    "B": "uint8_t",
    "b": "int8_t",
    "H": "uint16_t",
    "h": "int16_t",
    "I": "uint32_t",
    "i": "int32_t",
    "Q": "uint64_t",
    "q": "int64_t",
    "f": "float",
}
F32_MAX = 3.4028234663852886e38  # largest finite float32
_INT_RANGES = {
    code: (
        (0, 2 ** (8 * struct.calcsize(code)) - 1)
        if code.isupper()
        else (-(2 ** (8 * struct.calcsize(code) - 1)), 2 ** (8 * struct.calcsize(code) - 1) - 1)
    )
    for code in "BbHhIiQq"
}


@dataclasses.dataclass(frozen=True)
class WireField:
    """One field of a payload: name, struct code, element count (>1 = fixed array), enum type."""

    name: str
    code: str
    count: int = 1
    enum: type[enum.IntEnum] | None = None
    doc: str = dataclasses.field(default="", compare=False)  # for FIRMWARE.md, not in the hash

    @property
    def size(self) -> int:
        return struct.calcsize("<" + self.code) * self.count

    def describe(self) -> str:
        """Canonical text of the layout, part of the schema hash."""
        text = f"{self.name}:{self.code}"
        if self.count != 1:
            text += f"[{self.count}]"
        if self.enum is not None:
            text += f"={self.enum.__name__}"
        return text


# The helpers return the dataclass field; `Any`, as `dataclasses.field` is typed, so that the
# declaration `thrust_gf: float = f32()` type-checks against the field's own annotation.
def _wire(code: str, count: int, enum_type: Any, default: Any, doc: str) -> Any:
    return dataclasses.field(default=default, metadata={"wire": (code, count, enum_type, doc)})


_NO = dataclasses.MISSING


def u8(default: Any = _NO, *, doc: str = "") -> Any:
    return _wire("B", 1, None, default, doc)


def u16(default: Any = _NO, *, doc: str = "") -> Any:
    return _wire("H", 1, None, default, doc)


def u32(default: Any = _NO, *, doc: str = "") -> Any:
    return _wire("I", 1, None, default, doc)


def u64(default: Any = _NO, *, doc: str = "") -> Any:
    return _wire("Q", 1, None, default, doc)


def f32(default: Any = _NO, *, doc: str = "") -> Any:
    return _wire("f", 1, None, default, doc)


def enum_u8(enum_type: type[enum.IntEnum], default: Any = _NO, *, doc: str = "") -> Any:
    return _wire("B", 1, enum_type, default, doc)


def array_u16(count: int, default: Any = _NO, *, doc: str = "") -> Any:
    return _wire("H", count, None, default, doc)


@dataclasses.dataclass(frozen=True)
class MessageSpec:
    """Everything the codec needs about one message type."""

    msg_id: int
    name: str
    cls: type
    fields: tuple[WireField, ...]
    layout: struct.Struct
    # Derived once in __post_init__, not per frame; outside equality, the repr and the schema.
    _plan: _UnpackPlan = dataclasses.field(init=False, repr=False, compare=False)

    @property
    def size(self) -> int:
        return self.layout.size

    def describe(self) -> str:
        fields = " ".join(f.describe() for f in self.fields)
        return f"message 0x{self.msg_id:02x} {self.name} size={self.size} {fields}".rstrip()

    def pack(self, message: Any) -> bytes:
        """Payload bytes of `message`; ValueError names the field when a value does not fit."""
        values = self.fast_values(message)
        if values is not None:
            try:
                return self.layout.pack(*values)
            except (struct.error, OverflowError):
                pass  # out of range: the checked path below names the field
        flat = check_fields(self, message)
        try:
            return self.layout.pack(*flat)
        except struct.error as exc:  # pragma: no cover - _check_value catches these first
            raise ValueError(f"{self.name}: {exc}") from None

    def fast_values(self, message: Any) -> tuple | None:
        """The struct values of `message` when a cheap check proves them well-typed, else None.

        Well-typed: every field holds exactly its declared type (float, int, the enum class) and
        every float is finite. Ranges are left to `struct`, which raises on an integer that does
        not fit or a float beyond float32; `pack` then takes the checked path for the message.
        None also for messages with arrays, and whenever in doubt (e.g. an int in a float field).
        """
        plan = self._plan
        getter = plan.getter
        if getter is None:
            return () if not self.fields else None
        values = getter(message)
        if plan.single:
            values = (values,)
        if tuple(map(type, values)) != plan.types:
            return None
        for run in plan.float_runs:
            # The sum of magnitudes bounds each one and is NaN/inf if any is, so this admits
            # only what `_check_value` admits (in doubt, e.g. several values near the limit,
            # the checked path decides).
            if not sum(map(abs, values[run])) <= F32_MAX:
                return None
        return values

    def unpack(self, payload: bytes | memoryview, offset: int | None = None) -> Any:
        """The message in `payload` (exactly `size` bytes, or `size` bytes from `offset`).

        ValueError on an invalid value (an enum value without a member, a non-finite float).
        """
        raw = (
            self.layout.unpack(payload)
            if offset is None
            else self.layout.unpack_from(payload, offset)
        )
        plan = self._plan
        for run in plan.float_runs:
            # A sum of float32 values cannot overflow a double: it is finite iff every term is.
            if not math.isfinite(sum(raw[run])):
                self._raise_first_invalid(raw)
        if plan.simple:
            return plan.build(*raw)
        args = []
        for convert, start, stop in plan.converters:
            args.append(convert(raw[start] if stop is None else raw[start:stop]))
        return plan.build(*args)

    def _raise_first_invalid(self, raw: tuple) -> None:
        for convert, start, stop in self._plan.converters:
            convert(raw[start] if stop is None else raw[start:stop])

    def __post_init__(self) -> None:
        object.__setattr__(self, "_plan", _UnpackPlan.of(self))


@dataclasses.dataclass(frozen=True)
class _UnpackPlan:
    """How to turn struct values into a message fast: which slices are floats to check, and
    whether the values can go to the constructor as they are (no enums, no arrays)."""

    float_runs: tuple[slice, ...]
    simple: bool
    converters: tuple[tuple[Callable[[Any], Any], int, int | None], ...]
    # For packing (`fast_values`): one C-level getter of all fields (None when there are none or
    # an array is among them), whether it returns a bare value, and the exact expected types.
    getter: Callable[[Any], Any] | None
    single: bool
    types: tuple[type, ...]
    build: Callable[..., Any]  # the message from its field values (see fast_constructor)

    @classmethod
    def of(cls, spec: MessageSpec) -> _UnpackPlan:
        converters: list[tuple[Callable[[Any], Any], int, int | None]] = []
        runs: list[list[int]] = []
        index = 0
        for f in spec.fields:
            stop = None if f.count == 1 else index + f.count
            converters.append((_converter(spec.name, f), index, stop))
            if f.code == "f":
                if runs and runs[-1][1] == index:
                    runs[-1][1] = index + f.count
                else:
                    runs.append([index, index + f.count])
            index += f.count
        simple = all(f.enum is None and f.count == 1 for f in spec.fields)
        scalar = bool(spec.fields) and all(f.count == 1 for f in spec.fields)
        getter = operator.attrgetter(*(f.name for f in spec.fields)) if scalar else None
        types = tuple(f.enum or (float if f.code == "f" else int) for f in spec.fields)
        return cls(
            tuple(slice(a, b) for a, b in runs),
            simple,
            tuple(converters),
            getter,
            len(spec.fields) == 1,
            types,
            fast_constructor(spec.cls),
        )


def check_fields(spec: MessageSpec, message: Any) -> list[Any]:
    """The struct values of `message`, each checked; ValueError names the first that is bad."""
    flat: list[Any] = []
    for f in spec.fields:
        values = _as_tuple(f, getattr(message, f.name))
        for v in values:
            _check_value(spec.name, f, v)
        flat.extend(values)
    return flat


def _as_tuple(f: WireField, value: Any) -> tuple:
    if f.count == 1:
        return (value,)
    values = tuple(value)
    if len(values) != f.count:
        raise ValueError(f"{f.name}: expected {f.count} values, got {len(values)}")
    return values


def _check_value(message: str, f: WireField, value: Any) -> None:
    where = f"{message}.{f.name}"
    if f.code == "f":
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{where}: expected a number, got {value!r}")
        if not math.isfinite(value) or abs(value) > F32_MAX:
            raise ValueError(f"{where}: {value!r} is not a finite float32")
        return
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{where}: expected an integer, got {value!r}")
    if f.enum is not None and value not in f.enum._value2member_map_:
        raise ValueError(f"{where}: {value!r} is not a {f.enum.__name__}")
    low, high = _INT_RANGES[f.code]
    if not low <= value <= high:
        raise ValueError(f"{where}: {value} outside [{low}, {high}]")


def _converter(message: str, f: WireField) -> Callable[[Any], Any]:
    where = f"{message}.{f.name}"
    if f.enum is not None:
        members = f.enum._value2member_map_
        enum_name = f.enum.__name__

        def to_enum(value: int) -> Any:
            member = members.get(value)
            if member is None:
                raise ValueError(f"{where}: {value} is not a {enum_name}")
            return member

        return to_enum
    if f.code == "f":
        isfinite = math.isfinite

        def to_float(value: float) -> float:
            if not isfinite(value):
                raise ValueError(f"{where}: {value} is not finite")
            return value

        return to_float
    return _identity


def fast_constructor(cls: type) -> Callable[..., Any]:
    """A function building an instance of the slotted dataclass `cls` from all its fields, in order.

    A frozen dataclass's `__init__` sets each field with `object.__setattr__`, which costs about
    twice what setting the slot directly does; the decoder builds a message, a Header and a Frame
    per frame from values it has already checked, so it uses this instead. The function is
    generated (as `dataclasses` generates `__init__`) so each slot is set by one call.
    """
    names = [f.name for f in dataclasses.fields(cls)]
    if not names:
        return cls
    scope: dict[str, Any] = {"_new": object.__new__, "_cls": cls}
    body = ["    obj = _new(_cls)"]
    for i, name in enumerate(names):
        scope[f"_set{i}"] = cls.__dict__[name].__set__  # the slot's own descriptor
        body.append(f"    _set{i}(obj, {name})")
    params = ", ".join(names)
    source = f"def build_{cls.__name__}({params}):\n" + "\n".join(body) + "\n    return obj\n"
    exec(source, scope)  # noqa: S102 - names come from dataclass fields, not from input
    return scope[f"build_{cls.__name__}"]


def _identity(value: Any) -> Any:
    return value


REGISTRY: dict[int, MessageSpec] = {}

_Message = TypeVar("_Message")


# dataclass_transform tells type checkers that a decorated class is a frozen dataclass whose
# fields are declared with the helpers (a field has a default when the helper is given `default=`).
@dataclass_transform(
    frozen_default=True, field_specifiers=(u8, u16, u32, u64, f32, enum_u8, array_u16)
)
def message(msg_id: int) -> Callable[[type[_Message]], type[_Message]]:
    """Class decorator: make `cls` a frozen dataclass, derive its layout, register its id.

    The class also gets `MSG_ID` and `SPEC`; type checkers do not see them, so typed code reads
    them through `messages.spec_of(cls)`."""

    def register(cls: type[_Message]) -> type[_Message]:
        if not 0 < msg_id < 256:
            raise ValueError(f"{cls.__name__}: message id {msg_id} outside 1..255")
        if msg_id in REGISTRY:
            raise ValueError(f"{cls.__name__}: id 0x{msg_id:02x} already {REGISTRY[msg_id].name}")
        # Any: the class attributes added below are not expressible in the type system.
        built: Any = dataclasses.dataclass(frozen=True, slots=True)(cls)
        fields = []
        for dc_field in dataclasses.fields(built):
            if "wire" not in dc_field.metadata:
                raise TypeError(f"{cls.__name__}.{dc_field.name}: declare it with u8()/f32()/...")
            code, count, enum_type, doc = dc_field.metadata["wire"]
            fields.append(WireField(dc_field.name, code, count, enum_type, doc))
        layout = struct.Struct("<" + "".join(f"{f.count}{f.code}" for f in fields))
        spec = MessageSpec(msg_id, cls.__name__, built, tuple(fields), layout)
        built.MSG_ID = msg_id
        built.SPEC = spec
        REGISTRY[msg_id] = spec
        return built

    return register
