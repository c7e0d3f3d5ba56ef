"""Compile CasADi functions to C once and load the cached shared library on later starts.

The fast back ends evaluate their stage Jacobians through generated C. Building takes seconds, so
a build is cached under a content hash: the generated C source (which encodes the model, the
parameters and the horizon) plus the compiler and flags. The cache directory is
`$RGBLIMP_CACHE_DIR` if set, else `$XDG_CACHE_HOME/rgblimp`, else `~/.cache/rgblimp`.

Safe under concurrent processes: each process compiles to its own temporary name and renames the
result into place (rename is atomic within one filesystem), so a reader never sees a half-written
library, and two builders of the same hash produce the same file.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path

import casadi as ca
import numpy as np

from firmware_protocol import native

_CFLAGS = ("-O2", "-fPIC", "-shared", "-march=native")
"""-O2 rather than -O3: same speed here for this straight-line code, much shorter builds."""


on_build: Callable[[str], None] | None = None
"""Called with a function's name just before it is compiled (a cache miss): the commands say so
to the operator, since a first run spends seconds here. Never called when the cache has it."""


class CodegenError(RuntimeError):
    """No C compiler, or the generated code did not compile."""


# One cache for every compiled piece: the codec's C fast path lives there too.
cache_dir = native.cache_dir


def compiler() -> str:
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name and shutil.which(name):
            return name
    raise CodegenError("no C compiler found (set CC or install gcc)")


def compiled(function: ca.Function, *, verbose: bool = False) -> ca.Function:
    """`function` as generated C, compiled and loaded; same name, inputs and outputs.

    The first call for a given function builds `<cache>/<name>-<hash>.so`; later calls (in this or
    any other process) load it without compiling.
    """
    name = function.name()
    with tempfile.TemporaryDirectory(prefix="rgblimp-cg-") as tmp:
        c_file = f"{name}.c"
        gen = ca.CodeGenerator(c_file, {"with_header": False})
        gen.add(function)
        cwd = os.getcwd()
        try:
            os.chdir(tmp)
            gen.generate()
        finally:
            os.chdir(cwd)
        source = (Path(tmp) / c_file).read_bytes()
        cc = compiler()
        digest = hashlib.sha256(source + repr((cc, _CFLAGS)).encode()).hexdigest()[:16]
        target_dir = cache_dir()
        target_dir.mkdir(parents=True, exist_ok=True)
        target = target_dir / f"{name}-{digest}.so"
        if not target.exists():
            if on_build is not None:
                on_build(name)
            partial = target_dir / f".{name}-{digest}.{os.getpid()}.tmp.so"
            command = [cc, *_CFLAGS, str(Path(tmp) / c_file), "-o", str(partial), "-lm"]
            result = subprocess.run(command, capture_output=True, text=True, check=False)
            if result.returncode != 0:
                partial.unlink(missing_ok=True)
                raise CodegenError(f"compiling {name} failed: {result.stderr[-2000:]}")
            os.replace(partial, target)
            if verbose:
                print(f"built {target}")
    return ca.external(name, str(target))


class BufferedCall:
    """Calls a dense-output Function through numpy buffers, without CasADi's DM conversions.

    Inputs are copied into preallocated column-major arrays; outputs are returned as views of
    preallocated arrays (valid until the next call; copy what must persist).
    """

    def __init__(self, function: ca.Function):
        self._buf, self._eval = function.buffer()
        # casadi's stubs list the buffer's size as a further argument of set_arg/set_res; the
        # wrapper takes it from the buffer itself (hence the ignores). `arr.data` is the array's
        # memoryview, the same as memoryview(arr).
        self._args: list[np.ndarray] = []
        for i in range(function.n_in()):
            sp = function.sparsity_in(i)
            if not sp.is_dense():
                raise ValueError(f"{function.name()}: input {i} must be dense")
            arr = np.zeros((sp.size2(), sp.size1()))
            self._buf.set_arg(i, arr.data)  # type: ignore[call-arg]
            self._args.append(arr)
        self._outs: list[np.ndarray] = []
        for i in range(function.n_out()):
            sp = function.sparsity_out(i)
            if not sp.is_dense():
                raise ValueError(f"{function.name()}: output {i} must be dense")
            arr = np.zeros((sp.size2(), sp.size1()))
            self._buf.set_res(i, arr.data)  # type: ignore[call-arg]
            # Column vectors come back 1-D, matrices as (rows, cols) views of the buffer.
            self._outs.append(arr.reshape(-1) if sp.size2() == 1 else arr.T)

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        for dst, src in zip(self._args, args, strict=True):
            dst[...] = np.asarray(src, dtype=float).reshape(dst.T.shape).T
        self._eval()
        return self._outs
