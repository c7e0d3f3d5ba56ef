"""Each station sub-package exports its public names from its __init__ (DESIGN.md)."""

from __future__ import annotations

import importlib

import pytest

from tests.unit.test_layering import RANKS

PACKAGES = [r for r in RANKS if r not in ("commands", "cli")]


@pytest.mark.parametrize("package", PACKAGES)
def test_the_package_exports_its_public_names(package):
    module = importlib.import_module(f"station.{package}")
    exported = getattr(module, "__all__", None)
    assert exported, f"station.{package} exports nothing"
    missing = [name for name in exported if not hasattr(module, name)]
    assert not missing, missing
    assert module.__doc__ and len(module.__doc__) > 40
