"""`rgblimp bench-link --json`: the documented shape and sane values (never its speed)."""

from __future__ import annotations

import json
import subprocess
import sys

from tests.integration.conftest import ROOT


def test_bench_link_json_has_the_documented_shape():
    count = 40
    result = subprocess.run(
        [sys.executable, "-m", "station.cli", "bench-link", "--json",
         "--count", str(count), "--warmup", "10", "--interval-us", "200"],
        capture_output=True, text=True, timeout=120, cwd=ROOT,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    for transport in ("raw_udp", "udp", "zenoh"):
        figures = report[transport]
        assert figures["n"] == count, (transport, figures)
        assert 0 < figures["p50_us"] <= figures["p99_us"], (transport, figures)
    assert report["encode_per_s"] > 0 and report["decode_per_s"] > 0


def test_bench_link_refuses_a_bad_count():
    result = subprocess.run(
        [sys.executable, "-m", "station.cli", "bench-link", "--count", "0"],
        capture_output=True, text=True, timeout=60, cwd=ROOT,
    )  # fmt: skip
    assert result.returncode == 2
    assert "--count must be at least 1" in result.stderr
