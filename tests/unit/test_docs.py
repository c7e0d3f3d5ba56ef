"""Docstrings hold decisions, docs/experiments.md the figures behind them (DESIGN.md example 13).

A docstring or comment that leans on a measurement cites the page's section as
"(docs/experiments.md, <Section>)". These tests keep both sides honest: every cited section is a
heading of the page, every mention of the page names one, the page's commands and scripts name
what exists, and no before → after figure or latency percentile creeps back into the code.
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import io
import re
import tokenize
from pathlib import Path

from station.cli import build_parser

ROOT = Path(__file__).resolve().parents[2]
PAGE_PATH = ROOT / "docs" / "experiments.md"
PAGE = PAGE_PATH.read_text()
CODE_ROOMS = ("station", "comms", "firmware_protocol", "sim_device", "ui")
CITATION = re.compile(r"docs/experiments\.md, ([^()]+?)\)")
MENTION = re.compile(r"experiments\.md")
LAB_NOTES = (
    re.compile(r"\d\s*(?:→|->)\s*~?\d"),  # a before → after figure
    re.compile(r"\bp(?:50|99)\b[^.]{0,40}?\d+(?:\.\d+)?\s*(?:us|µs|ms)\b"),  # a percentile
)


def _flat(text: str) -> str:
    """One line: line breaks, their indentation and comment markers become one space."""
    return re.sub(r"\s*\n\s*(?:#\s*)?", " ", text)


def _citing_files() -> list[Path]:
    files = [p for room in (*CODE_ROOMS, "tests") for p in sorted((ROOT / room).rglob("*.py"))]
    return [p for p in files if p != Path(__file__).resolve()] + [ROOT / "README.md"]


def _headings() -> set[str]:
    return set(re.findall(r"^## (.+?)\s*$", PAGE, flags=re.MULTILINE))


def _citations() -> list[tuple[str, str]]:
    return [
        (str(path.relative_to(ROOT)), section.strip())
        for path in _citing_files()
        for section in CITATION.findall(_flat(path.read_text()))
    ]


def _docstrings_and_comments(path: Path) -> list[tuple[int, str]]:
    source = path.read_text()
    texts = [
        (node.lineno, node.value.value)
        for node in ast.walk(ast.parse(source))
        if isinstance(node, ast.Expr)
        and isinstance(node.value, ast.Constant)
        and isinstance(node.value.value, str)
    ]
    texts += [
        (tok.start[0], tok.string)
        for tok in tokenize.generate_tokens(io.StringIO(source).readline)
        if tok.type == tokenize.COMMENT
    ]
    return texts


def _python_blocks() -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", PAGE, flags=re.MULTILINE | re.DOTALL)


def test_every_cited_section_is_a_heading_of_the_page():
    citations = _citations()
    assert len(citations) >= 10, "the code cites the page far less than it did"
    missing = sorted({c for c in citations if c[1] not in _headings()})
    assert not missing, f"cited sections that docs/experiments.md lacks: {missing}"


def test_every_mention_of_the_page_names_its_section():
    vague = [
        str(path.relative_to(ROOT))
        for path in _citing_files()
        if len(MENTION.findall(path.read_text())) != len(CITATION.findall(_flat(path.read_text())))
    ]
    assert not vague, f'say "(docs/experiments.md, <Section>)" in {vague}'


def test_every_rgblimp_command_on_the_page_is_a_real_subcommand():
    named = set(re.findall(r"\brgblimp ([a-z][a-z-]*)", PAGE))
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert named, "the page quotes no rgblimp command"
    assert named <= set(sub.choices), named - set(sub.choices)


def test_every_module_the_page_runs_exists():
    modules = set(re.findall(r"\bpython -m ([\w.]+)", PAGE))
    assert modules
    assert not [m for m in modules if importlib.util.find_spec(m) is None]


def test_every_script_on_the_page_parses_and_imports_names_that_exist():
    blocks = _python_blocks()
    assert blocks, "the page has no scripts"
    for block in blocks:
        for node in ast.walk(ast.parse(block)):
            if isinstance(node, ast.ImportFrom) and node.module:
                module = importlib.import_module(node.module)
                for alias in node.names:
                    assert hasattr(module, alias.name), f"{node.module}.{alias.name}"
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    assert importlib.util.find_spec(alias.name), alias.name


def test_no_before_after_figure_or_latency_percentile_in_docstrings_and_comments():
    found = [
        f"{path.relative_to(ROOT)}:{line}: {match.group(0)}"
        for room in CODE_ROOMS
        for path in sorted((ROOT / room).rglob("*.py"))
        for line, text in _docstrings_and_comments(path)
        for pattern in LAB_NOTES
        for match in pattern.finditer(_flat(text))
    ]
    assert not found, "figures belong in docs/experiments.md: " + "; ".join(found)
