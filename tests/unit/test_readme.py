"""The README's two command lines are the ones CI runs, and every listed command exists."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

from station.cli import build_parser

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text()


def _indented_commands() -> list[str]:
    return [line[4:] for line in README.splitlines() if re.match(r"^    pip install ", line)]


def test_readme_has_exactly_the_two_install_lines_near_the_top():
    commands = _indented_commands()
    assert len(commands) == 2, commands
    run, test = commands
    assert run.startswith("pip install . && rgblimp ")
    assert test.startswith("pip install '.[test]' && ") and "pytest" in test
    assert README.index(test) < 1500, "the two commands belong near the top"


def test_ci_runs_the_readme_test_line():
    result = subprocess.run(
        ["bash", "-c", "grep -E \"^    pip install '\\.\\[test\\]'\" README.md | head -n 1"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    )
    assert result.stdout.strip() == _indented_commands()[1]
    assert 'bash -c "$test_cmd"' in (ROOT / ".ci" / "run").read_text()


def test_every_command_in_the_readme_table_is_a_real_subcommand():
    listed = set(re.findall(r"^\| `rgblimp ([a-z-]+)", README, flags=re.MULTILINE))
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert listed, "the README lists no commands"
    assert listed <= set(sub.choices), listed - set(sub.choices)
    assert set(sub.choices) <= listed, f"undocumented: {set(sub.choices) - listed}"


def test_cli_help_works_without_a_traceback():
    result = subprocess.run(
        [sys.executable, "-m", "station.cli", "--help"], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0 and "rgblimp" in result.stdout


def _table_rows() -> dict[str, str]:
    """The command cell of each row of the README's command table, by subcommand."""
    rows = {}
    for line in README.splitlines():
        match = re.match(r"^\| `rgblimp ([a-z-]+)", line)
        if match:
            rows[match.group(1)] = re.split(r"(?<!\\)\|", line)[1]
    return rows


def test_every_option_of_every_command_is_in_the_readme_table():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    rows = _table_rows()
    missing = []
    for name, command in sub.choices.items():
        options = [o for a in command._actions for o in a.option_strings if o.startswith("--")]
        for option in options:
            if option != "--help" and not re.search(
                re.escape(option) + r"(?![\w-])", rows.get(name, "")
            ):
                missing.append(f"rgblimp {name} {option}")
    assert not missing, "options missing from the README's command table: " + ", ".join(missing)


def test_the_layout_table_lists_every_station_subpackage():
    from tests.unit.test_layering import RANKS

    listed = set(re.findall(r"^\| `station/(\w+)/`", README, flags=re.MULTILINE))
    packages = {r for r in RANKS if r != "cli"}
    assert packages <= listed, packages - listed
    for folder in ("examples", "docs"):
        assert f"| `{folder}/` |" in README
