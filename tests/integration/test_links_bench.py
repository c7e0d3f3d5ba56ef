"""`rgblimp bench-link --json`: the documented shape and sane values (never its speed)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from firmware_protocol import native
from tests.integration.conftest import ROOT


def test_bench_link_json_has_the_documented_shape():
    count = 40
    result = subprocess.run(
        [sys.executable, "-m", "station.cli", "bench-link", "--json",
         "--count", str(count), "--warmup", "10", "--interval-us", "200", "--rounds", "2"],
        capture_output=True, text=True, timeout=120, cwd=ROOT,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    for transport in ("raw_udp", "udp", "zenoh"):
        figures = report[transport]
        assert figures["n"] == count, (transport, figures)
        assert 0 < figures["p50_us"] <= figures["p99_us"], (transport, figures)
    assert report["encode_per_s"] > 0 and report["decode_per_s"] > 0
    assert report["udp_p50_ratio"] == report["udp"]["p50_us"] / report["raw_udp"]["p50_us"]
    assert report["udp_receiver"] == "caller"  # as the station reads its device link
    for key in ("loadavg_start", "loadavg_end"):
        assert len(report[key]) == 3 and all(load >= 0 for load in report[key]), report[key]
    assert report["cpus"] == len(os.sched_getaffinity(0))
    assert (report["codec"], report["codec_detail"]) == native.status()


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="--pin needs two CPUs")
def test_bench_link_pinned_with_a_udp_receive_thread_zenoh_parameters_and_the_python_codec():
    result = subprocess.run(
        [sys.executable, "-m", "station.cli", "bench-link", "--json", "--count", "20",
         "--warmup", "5", "--pin", "--udp-receiver", "thread",
         "--zenoh-params", "lowlatency=1&ring=64", "--codec", "python"],
        capture_output=True, text=True, timeout=120, cwd=ROOT,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["pinned"] is True and report["zenoh_params"] == "lowlatency=1&ring=64"
    assert report["udp_receiver"] == "thread"
    assert report["codec"] == "python" and report["codec_detail"] == "--codec python"
    assert all(report[t]["n"] == 20 for t in ("raw_udp", "udp", "zenoh")), report


@pytest.mark.parametrize("option", ["--count", "--rounds"])
def test_bench_link_refuses_a_bad_count(option):
    result = subprocess.run(
        [sys.executable, "-m", "station.cli", "bench-link", option, "0"],
        capture_output=True, text=True, timeout=60, cwd=ROOT,
    )  # fmt: skip
    assert result.returncode == 2
    assert f"{option} must be at least 1" in result.stderr
