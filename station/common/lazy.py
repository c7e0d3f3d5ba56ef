"""A package's public names imported on first use (PEP 562's module `__getattr__`).

Why: `import station.runtime.priority` runs `station/runtime/__init__.py` first; when that
imports every module of the package to export its names, a process that needs one small module
(the device-emulator child: the priority call, the wind scenarios) waits for the flight core,
SciPy and the solvers it never uses. With `__getattr__ = lazy_exports(__name__, EXPORTS)` the
names stay importable from the package (`from station.runtime import StationRuntime`) and cost
their module's import only when someone asks for them; the package imports them again under
`TYPE_CHECKING` for the type checker.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping


def lazy_exports(
    package: str, exports: Mapping[str, str]
) -> tuple[Callable[[str], object], list[str]]:
    """`package`'s `__getattr__` and `__all__`, for `exports`: each module of the package and
    the names (space-separated) it exports."""
    module_of = {name: module for module, names in exports.items() for name in names.split()}

    def __getattr__(name: str) -> object:
        module = module_of.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(f"{package}.{module}"), name)

    return __getattr__, sorted(module_of)
