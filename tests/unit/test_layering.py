"""The import rules of DESIGN.md, enforced by parsing every module's imports."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PROJECT = {"station", "comms", "firmware_protocol", "ui", "sim_device"}

# Which project packages each room may import (itself always allowed).
ALLOWED = {
    "firmware_protocol": set(),
    "comms": {"firmware_protocol"},
    "station": {"firmware_protocol", "comms"},
    "sim_device": {"firmware_protocol", "comms"},
    "ui": {"station", "comms", "firmware_protocol"},
}
# The composition root: the CLI commands and the lockstep/validation runners put the station and
# the emulated vehicle together. No other station module may import sim_device.
COMPOSITION_ROOT = (
    "station.commands",
    "station.simulation",
    "station.experiments",
)


def _modules(package: str):
    for path in sorted((ROOT / package).rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        name = ".".join(rel.parts)
        if name.endswith(".__init__"):
            name = name[: -len(".__init__")]
        yield name, path


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module)
    return found


def test_every_room_imports_only_what_design_allows():
    problems = []
    for room, allowed in ALLOWED.items():
        for name, path in _modules(room):
            extra = set(allowed)
            if name.startswith(COMPOSITION_ROOT):
                extra.add("sim_device")
            if name.startswith("station.commands"):
                extra.add("ui")  # the CLI (composition root) starts the dashboard
            for imported in _imports(path):
                top = imported.split(".")[0]
                if top in PROJECT and top != room and top not in extra:
                    problems.append(f"{name} imports {imported}")
    assert not problems, "layering violations:\n" + "\n".join(problems)


def test_firmware_protocol_uses_only_the_standard_library():
    stdlib = set(sys.stdlib_module_names) | {"__future__"}
    problems = []
    for name, path in _modules("firmware_protocol"):
        for imported in _imports(path):
            top = imported.split(".")[0]
            if top not in stdlib and top != "firmware_protocol":
                problems.append(f"{name} imports {imported}")
    assert not problems, "firmware_protocol must be stdlib-only:\n" + "\n".join(problems)


def test_every_module_has_a_docstring():
    missing = []
    for room in ALLOWED:
        for name, path in _modules(room):
            tree = ast.parse(path.read_text())
            if ast.get_docstring(tree) is None:
                missing.append(name)
    assert not missing, "modules without a docstring: " + ", ".join(missing)


def test_the_checker_catches_a_violation(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text('"""x"""\nimport station.model.dynamics\nfrom ui import dashboard\n')
    assert {"station.model.dynamics", "ui"} <= _imports(bad)
