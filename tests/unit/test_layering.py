"""The import rules of DESIGN.md, enforced by parsing every module's imports, transitively.

Rooms (the top-level folders) import only what the table in DESIGN.md allows; inside `station`,
sub-packages are ranked and a module never imports a higher-ranked one; only the composition
root (simulation shells, experiments, commands) reaches sim_device, and only the commands reach
ui. "Reaches" follows every import through the project's modules (including lazy imports inside
functions and the package `__init__`s an import runs), so a rule cannot be dodged through a
middle module. The clock-free rooms (model, problems, estimation, control, flight) use no
sockets, threads or wall-clock reads, directly or through station modules they reach.
"""

from __future__ import annotations

import ast
import sys
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PROJECT = ("station", "comms", "firmware_protocol", "ui", "sim_device")

ALLOWED = {
    "firmware_protocol": set(),
    "comms": {"firmware_protocol"},
    "station": {"firmware_protocol", "comms"},
    "sim_device": {"firmware_protocol", "comms"},
    "ui": {"station", "comms", "firmware_protocol"},
}
"""Which rooms each room may import (itself always allowed)."""

RANKS = (
    "common",
    "params",
    "model",
    "problems",
    "estimation",
    "control",
    "flight",
    "mocap",
    "runtime",
    "simulation",
    "experiments",
    "commands",
    "cli",
)
"""station's sub-packages, lowest first: a module imports only its own rank and lower ones."""
COMPOSITION_ROOT = ("simulation", "experiments", "commands", "cli")
"""May reach sim_device (they put the station and the emulated vehicle together)."""
REACHES_UI = ("commands", "cli")
CLOCK_FREE = ("model", "problems", "estimation", "control", "flight")
FORBIDDEN_MODULES = ("socket", "threading", "asyncio", "multiprocessing", "concurrent", "comms")
FORBIDDEN_CALLS = {
    ("time", "time"),
    ("time", "time_ns"),
    ("time", "monotonic"),
    ("time", "monotonic_ns"),
    ("time", "sleep"),
    ("datetime", "now"),
}
"""Clock reads and waits; `time.perf_counter` stays allowed: it times a solve for its statistics
(DESIGN.md example 9), it does not tell the flight what time it is."""


def _module_path(name: str) -> Path | None:
    base = ROOT.joinpath(*name.split("."))
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.exists():
            return candidate
    return None


def _all_modules() -> dict[str, Path]:
    found = {}
    for room in PROJECT:
        for path in sorted((ROOT / room).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            found[name] = path
    return found


MODULES = _all_modules()


def _imported_names(tree: ast.AST) -> set[str]:
    """Every module an `import` anywhere in the tree names (for `from X import n`, X.n when it
    is a module, else X)."""
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module)
            for alias in node.names:
                if f"{node.module}.{alias.name}" in MODULES:
                    found.add(f"{node.module}.{alias.name}")
    return found


def _with_parents(name: str) -> set[str]:
    """Importing a.b.c runs a/__init__, a/b/__init__ and a.b.c."""
    parts = name.split(".")
    return {".".join(parts[: i + 1]) for i in range(len(parts))}


@cache
def direct(name: str) -> frozenset[str]:
    """The project modules (with their packages) one module's imports run."""
    tree = ast.parse(MODULES[name].read_text(), filename=str(MODULES[name]))
    out: set[str] = set()
    for imported in _imported_names(tree):
        if imported.split(".")[0] in PROJECT:
            out |= {m for m in _with_parents(imported) if m in MODULES}
    out.discard(name)
    return frozenset(out)


@cache
def reached(name: str) -> frozenset[str]:
    """Every project module importing `name` can run, transitively."""
    seen: set[str] = set()
    todo = [name]
    while todo:
        current = todo.pop()
        for nxt in direct(current):
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    seen.discard(name)
    return frozenset(seen)


def station_rank(name: str) -> str | None:
    """The sub-package (rank) of a station module; None for the package itself."""
    parts = name.split(".")
    return parts[1] if parts[0] == "station" and len(parts) > 1 else None


def violations(name: str) -> list[str]:
    room, rank = name.split(".")[0], station_rank(name)
    problems = []
    for other in reached(name):
        other_room, other_rank = other.split(".")[0], station_rank(other)
        if other_room != room and other_room not in ALLOWED[room]:
            if not (other_room == "sim_device" and rank in COMPOSITION_ROOT) and not (
                other_room == "ui" and rank in REACHES_UI
            ):
                problems.append(f"{name} reaches {other}")
        elif (
            room == other_room == "station"
            and rank
            and other_rank
            and RANKS.index(other_rank) > RANKS.index(rank)
        ):
            problems.append(f"{name} (rank {rank}) reaches {other} (rank {other_rank})")
    return problems


def test_every_station_subpackage_has_a_rank():
    packages = {station_rank(n) for n in MODULES if n.startswith("station.")}
    assert packages == set(RANKS), packages ^ set(RANKS)


def test_every_module_reaches_only_what_design_allows():
    problems = [p for name in MODULES for p in violations(name)]
    assert not problems, "layering violations:\n" + "\n".join(sorted(problems))


def _clock_and_threads(name: str) -> list[str]:
    tree = ast.parse(MODULES[name].read_text())
    found = []
    for imported in _imported_names(tree):
        if imported.split(".")[0] in FORBIDDEN_MODULES:
            found.append(f"{name} imports {imported}")
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
            if (node.value.id, node.attr) in FORBIDDEN_CALLS:
                found.append(f"{name} reads {node.value.id}.{node.attr}")
        elif isinstance(node, ast.ImportFrom) and node.module in ("time", "datetime"):
            for alias in node.names:
                if (node.module, alias.name) in FORBIDDEN_CALLS:
                    found.append(f"{name} imports {node.module}.{alias.name}")
    return found


def test_the_clock_free_rooms_use_no_sockets_threads_or_clock():
    problems = []
    for name in MODULES:
        if station_rank(name) in CLOCK_FREE:
            for module in {name} | {m for m in reached(name) if m.startswith("station.")}:
                problems += _clock_and_threads(module)
    assert not problems, "\n".join(sorted(set(problems)))


def test_firmware_protocol_uses_only_the_standard_library():
    stdlib = set(sys.stdlib_module_names) | {"__future__"}
    problems = []
    for name, path in MODULES.items():
        if name.startswith("firmware_protocol"):
            for imported in _imported_names(ast.parse(path.read_text())):
                top = imported.split(".")[0]
                if top not in stdlib and top != "firmware_protocol":
                    problems.append(f"{name} imports {imported}")
    assert not problems, "firmware_protocol must be stdlib-only:\n" + "\n".join(problems)


def test_every_module_has_a_docstring():
    missing = [n for n, p in MODULES.items() if ast.get_docstring(ast.parse(p.read_text())) is None]
    assert not missing, "modules without a docstring: " + ", ".join(missing)


def test_the_checker_catches_a_violation_through_a_middle_module(monkeypatch, tmp_path):
    # station.control.fake -> station.flight.fake2 (a higher rank) -> sim_device.plant
    fake = {
        "station.control.fake": "from station.flight import fake2\n",
        "station.flight.fake2": "def f():\n    import sim_device.plant\n",
        "station.flight.fake3": "import time\nt = time.monotonic()\n",
    }
    for module, source in fake.items():
        path = tmp_path / f"{module}.py"
        path.write_text(f'"""x"""\n{source}')
        monkeypatch.setitem(MODULES, module, path)
    direct.cache_clear()
    reached.cache_clear()
    try:
        problems = violations("station.control.fake")
        assert "station.control.fake (rank control) reaches station.flight.fake2 (rank flight)" in (
            problems
        )
        assert "station.control.fake reaches sim_device.plant" in problems
        assert _clock_and_threads("station.flight.fake3") == ["station.flight.fake3 reads "
                                                              "time.monotonic"]  # fmt: skip
    finally:
        direct.cache_clear()
        reached.cache_clear()
