"""Generated C: same numbers as CasADi's VM, built once per content, loaded from the cache after."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from station.model import codegen


def _function(scale: float) -> ca.Function:
    x = ca.SX.sym("x", 3)
    y = ca.vertcat(ca.sin(x[0]) * x[1], scale * x[2] ** 2, ca.exp(-x[0] * x[2]))
    return ca.Function("cg_probe", [x], [y, ca.densify(ca.jacobian(y, x))])


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("RGBLIMP_CACHE_DIR", str(tmp_path))
    return tmp_path


def test_compiled_matches_the_vm_and_is_cached(cache):
    fn = _function(2.0)
    built = codegen.compiled(fn)
    libs = sorted(cache.glob("cg_probe-*.so"))
    assert len(libs) == 1
    stamp = libs[0].stat().st_mtime_ns
    x = np.array([0.3, -1.2, 0.7])
    for a, b in zip(built(x), fn(x), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-14)
    codegen.compiled(fn)  # second time: loaded, not rebuilt
    assert sorted(cache.glob("cg_probe-*.so")) == libs
    assert libs[0].stat().st_mtime_ns == stamp
    codegen.compiled(_function(3.0))  # different content: a new library
    assert len(list(cache.glob("cg_probe-*.so"))) == 2
    assert not list(cache.glob(".*.tmp.so"))


def test_concurrent_builds_of_the_same_function_agree(cache):
    here = str(Path(__file__).parent)
    script = (
        f"import sys; sys.path.insert(0, {here!r}); import numpy as np;"
        "from station.model import codegen;"
        "from test_codegen import _function; f = codegen.compiled(_function(5.0));"
        "print(float(np.asarray(f([0.1, 0.2, 0.3])[0]).ravel()[1]))"
    )
    procs = [
        subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    outs = [p.communicate(timeout=120)[0].strip() for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert outs[0] == outs[1] and float(outs[0]) == pytest.approx(5.0 * 0.09)
    assert len(list(cache.glob("cg_probe-*.so"))) == 1


def test_buffered_call_matches_a_plain_call():
    fn = _function(2.0)
    call = codegen.BufferedCall(fn)
    x = np.array([0.5, 0.1, -0.4])
    y, jac = call(x)
    np.testing.assert_allclose(y.ravel(), np.asarray(fn(x)[0]).ravel())
    np.testing.assert_allclose(jac, np.asarray(fn(x)[1]))
