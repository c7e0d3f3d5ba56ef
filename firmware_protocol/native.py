"""The codec's fast path in C: built with the system C compiler on first use, cached, loaded.

Why: on the latency path (a frame after each sleep, cold caches) the pure-Python fast path spends
most of a signed Setpoint's encode and decode in interpreter dispatch; the C version
(`native_codec.c`, one call per frame, the firmware's own CRC/SHA-256/HMAC code) costs a fraction
of that (docs/experiments.md, Codec fast path). It is an accelerator only: the codec works the
same without it (fastpath.py, then the general path), and anything the C code finds unusual goes
to the Python paths, which decide. `status()` says which is in use and why.

Build: `native_codec.c` (which includes `c/rgblimp_protocol.c`) is compiled with the compiler
and flags Python was built with (sysconfig's LDSHARED, else `cc -shared`) against this Python's
headers, once per content hash of the sources, the Python version and the command, into
`$RGBLIMP_CACHE_DIR` (else `$XDG_CACHE_HOME/rgblimp`, else `~/.cache/rgblimp`: the same place
as the station's compiled solvers: station/model/codegen.py uses this `cache_dir`). A process
compiles to its own temporary name and renames it into place, so concurrent first starts are
safe. No compiler or no Python headers: the Python paths are used, and `status()` says why.

`RGBLIMP_NATIVE_CODEC=0` in the environment turns it off (for comparisons: bench-link --json
reports which codec ran).
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import os
import shlex
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path
from types import ModuleType

ABI = 1  # native_codec.c's NATIVE_ABI
_HERE = Path(__file__).resolve().parent
SOURCES = (
    _HERE / "native_codec.c",
    _HERE / "c" / "rgblimp_protocol.c",
    _HERE / "c" / "rgblimp_protocol.h",
)
_MODULE = "firmware_protocol._rgblimp_native"
_BUILD_TIMEOUT_S = 120

_loaded: ModuleType | None = None
_reason = "not tried yet"


def cache_dir() -> Path:
    explicit = os.environ.get("RGBLIMP_CACHE_DIR")
    if explicit:
        return Path(explicit)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "rgblimp"


def _compile_command() -> list[str] | None:
    """The shared-library command Python's own extensions are built with, or `cc -shared`."""
    ldshared = shlex.split(sysconfig.get_config_var("LDSHARED") or "")
    if ldshared and shutil.which(ldshared[0]):
        command = ldshared
    else:
        cc = next(
            (c for c in (os.environ.get("CC"), "cc", "gcc", "clang") if c and shutil.which(c)), None
        )
        if cc is None:
            return None
        command = [cc, "-shared"]
    include = sysconfig.get_paths()["include"]
    return [*command, "-O2", "-fPIC", "-std=c99", f"-I{include}", f"-I{_HERE}"]


def _build(command: list[str], target: Path) -> str | None:
    """Compile into `target` (atomically); None, or why it failed."""
    if not (Path(sysconfig.get_paths()["include"]) / "Python.h").exists():
        return "this Python has no C headers (Python.h; e.g. apt-get install python3-dev)"
    partial = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        result = subprocess.run(
            [*command, str(SOURCES[0]), "-o", str(partial), "-lm"],
            capture_output=True,
            text=True,
            timeout=_BUILD_TIMEOUT_S,
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        partial.unlink(missing_ok=True)
        return f"the C compiler could not run (cache {target.parent}): {exc}"
    if result.returncode != 0:
        partial.unlink(missing_ok=True)
        last = result.stderr.strip().splitlines()[-3:]
        return "the C build failed: " + " | ".join(last)
    try:
        os.replace(partial, target)
    except OSError as exc:
        partial.unlink(missing_ok=True)
        return f"the compiled codec could not be put in the cache: {exc}"
    return None


def _load(path: Path) -> ModuleType:
    loader = importlib.machinery.ExtensionFileLoader(_MODULE, str(path))
    spec = importlib.util.spec_from_file_location(_MODULE, path, loader=loader)
    if spec is None:
        raise ImportError(f"{path} cannot be loaded as the module {_MODULE}")
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    if getattr(module, "ABI", None) != ABI:
        raise ImportError(f"{path} has ABI {getattr(module, 'ABI', None)}, expected {ABI}")
    return module


def target_path(command: list[str]) -> Path:
    """Where the build of these sources with `command` for this Python is cached."""
    digest = hashlib.sha256(repr((command, sys.version)).encode())
    for source in SOURCES:
        digest.update(source.read_bytes())
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    return cache_dir() / f"native-codec-{digest.hexdigest()[:16]}{suffix}"


def load() -> ModuleType | None:
    """The compiled module (building it on first use), or None; `status()` says why not."""
    global _loaded, _reason
    if _loaded is not None or _reason != "not tried yet":
        return _loaded
    if os.environ.get("RGBLIMP_NATIVE_CODEC", "1") == "0":
        _reason = "turned off (RGBLIMP_NATIVE_CODEC=0)"
        return None
    command = _compile_command()
    if command is None:
        _reason = "no C compiler found (set CC or install gcc)"
        return None
    try:
        target = target_path(command)
    except (OSError, RuntimeError) as exc:  # unreadable sources, no home directory
        _reason = f"no place to build the C codec: {exc}"
        return None
    # A cached file that does not load (truncated, from another build) is rebuilt once.
    for attempt in ("cached", "rebuilt"):
        if attempt == "rebuilt" or not target.exists():
            failure = _build(command, target)
            if failure is not None:
                _reason = failure
                return None
        try:
            _loaded = _load(target)
        except (ImportError, OSError) as exc:
            _reason = f"the compiled codec would not load: {exc}"
            continue
        _reason = f"compiled ({target})"
        return _loaded
    return None


def status() -> tuple[str, str]:
    """("c", where it was loaded from) or ("python", why not)."""
    load()
    return ("c" if _loaded is not None else "python", _reason)
