"""`rgblimp campaign` and `rgblimp report` as a user runs them: processes, a real Dask cluster
(the `dask scheduler` and `dask worker` commands on 127.0.0.1), figures on disk, flight logs."""

from __future__ import annotations

import functools
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.integration.cli import rgblimp

ROOT = Path(__file__).resolve().parents[2]
SMALL = ("--controllers", "pid,mhe-mpc", "--winds", "calm,crosswind-1.0", "--trials", "2",
         "--time-limit", "12")  # fmt: skip
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


_rgblimp = functools.partial(rgblimp, timeout=600, env=ENV)


def _json(*args: str) -> dict:
    result = _rgblimp(*args, "--json")
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


def _rows_without_timing(report: dict) -> list[dict]:
    return report["rows"]


@pytest.fixture(scope="module")
def local_runs():
    """The same small campaign in this process's child on 1 and on 2 local workers."""
    return {jobs: _json("campaign", *SMALL, "--jobs", str(jobs)) for jobs in (1, 2)}


def test_the_campaign_json_has_the_documented_shape(local_runs):
    report = local_runs[2]
    assert report["executor"] == "local x2" and report["flights"] == 8
    assert report["elapsed_s"] > 0 and report["mismatch"] is None
    rows = report["rows"]
    assert [(r["controller"], r["wind"]) for r in rows] == [
        ("pid", "calm"), ("mhe-mpc", "calm"),
        ("pid", "crosswind-1.0"), ("mhe-mpc", "crosswind-1.0"),
    ]  # fmt: skip
    for r in rows:
        assert r["trials"] == 2 and len(r["final_y_m"]) == 2
        assert r["final_y_mean_m"] == pytest.approx(sum(r["final_y_m"]) / 2)
        for key in ("final_y_std_m", "rmse_y_m", "rmse_psi_deg", "crmse_y_m", "crmse_psi_deg"):
            assert isinstance(r[key], float), key
        assert isinstance(r["corridor_exits"], int)
        assert all(e == "arena-end" for e in r["exit_reasons"]), r["exit_reasons"]
    mpc_cross = rows[3]
    assert 0 <= mpc_cross["wind_est_err_mps"] < 0.5, "the MHE sees the jet at x = 3 m"
    assert mpc_cross["wind_est_ned_mps"][1] > 0.3 and mpc_cross["wind_true_ned_mps"][1] > 0.3
    assert rows[2]["wind_est_err_mps"] is None
    # Paired trials: both controllers of a wind flew the same seeds.
    assert rows[0]["seeds"] == rows[1]["seeds"] != rows[2]["seeds"]
    assert {c["claim"] for c in report["claims"]} >= {"MHE-MPC's cRMSE of y at most half of PID's"}


def test_one_and_two_local_workers_give_the_same_rows(local_runs):
    assert local_runs[1]["executor"] == "in-process"
    assert _rows_without_timing(local_runs[1]) == _rows_without_timing(local_runs[2])


def _dask_command() -> str:
    beside = Path(sys.executable).parent / "dask"
    found = str(beside) if beside.exists() else shutil.which("dask")
    if found is None:
        pytest.fail("the `dask` command (pip install '.[test]' installs distributed) is missing")
    return found


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    """A real local Dask cluster: `dask scheduler` and `dask worker` (2 processes, 1 thread each)
    on 127.0.0.1; yields the scheduler's address; both stopped after this module's tests."""
    tmp_path = tmp_path_factory.mktemp("dask")
    dask = _dask_command()
    info = tmp_path / "scheduler.json"
    logs = [open(tmp_path / name, "w") for name in ("scheduler.log", "worker.log")]  # noqa: SIM115
    procs = [subprocess.Popen(
        [dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
         "--scheduler-file", str(info)], stdout=logs[0], stderr=subprocess.STDOUT, env=ENV,
    )]  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while not info.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert info.exists(), (tmp_path / "scheduler.log").read_text()
        address = json.loads(info.read_text())["address"]
        procs.append(subprocess.Popen(
            [dask, "worker", address, "--nworkers", "2", "--nthreads", "1", "--no-dashboard",
             "--host", "127.0.0.1", "--memory-limit", "0"],
            stdout=logs[1], stderr=subprocess.STDOUT, env=ENV,
        ))  # fmt: skip
        from distributed import Client

        with Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for proc in reversed(procs):
            proc.terminate()
        for proc in reversed(procs):
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        for log in logs:
            log.close()


def test_a_dask_cluster_flies_the_same_rows_as_the_local_workers(local_runs, dask_cluster):
    report = _json("campaign", *SMALL, "--scheduler", dask_cluster)
    assert report["executor"] == f"dask {dask_cluster}"
    assert report["executor_detail"]["kind"] == "dask"
    assert _rows_without_timing(report) == _rows_without_timing(local_runs[1])


def test_tune_runs_on_the_dask_cluster_too(dask_cluster):
    args = ("tune", "--configurations", "2", "--json")
    here = _json(*args, "--jobs", "1")
    there = _json(*args, "--scheduler", dask_cluster)
    assert here["front"] == there["front"] and here["paper"] == there["paper"]


def test_a_scheduler_that_does_not_answer_is_a_clear_error():
    result = _rgblimp("campaign", *SMALL, "--scheduler", "tcp://127.0.0.1:9",
                      "--scheduler-timeout", "2")  # fmt: skip
    assert result.returncode == 2
    assert "tcp://127.0.0.1:9" in result.stderr and "no Dask scheduler answered" in result.stderr
    assert "Traceback" not in result.stderr


def test_figures_are_written_for_every_wind(tmp_path):
    out = tmp_path / "figs"
    report = _json("campaign", "--controllers", "open-loop,mhe-mpc", "--winds", "crosswind-0.5",
                   "--trials", "1", "--jobs", "1", "--figures", str(out))  # fmt: skip
    names = sorted(p.name for p in out.iterdir())
    assert names == ["fig6_crosswind-0.5.png", "fig7_crosswind-0.5.png", "fig8_crosswind-0.5.png"]
    assert sorted(Path(p).name for p in report["figures"]) == names
    for name in names:
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000, name


def test_a_wind_file_named_like_a_scenario_flies_that_scenarios_trials(tmp_path, local_runs):
    wind = tmp_path / "fan.toml"
    wind.write_text('name = "crosswind-1.0"\n[[fan]]\nspeed_mps = 1.0\nsite = "crosswind"\n')
    report = _json("campaign", *SMALL[:2], "--wind-file", str(wind), "--trials", "2",
                   "--time-limit", "12", "--jobs", "2")  # fmt: skip
    filed = report["rows"]
    named = [r for r in local_runs[1]["rows"] if r["wind"] == "crosswind-1.0"]
    assert [r["wind_scenario"] for r in filed] == [str(wind)] * 2
    for a, b in zip(filed, named, strict=True):
        assert {**a, "wind_scenario": None} == {**b, "wind_scenario": None}


def test_a_mismatched_plant_is_flown_and_reported(local_runs):
    report = _json("campaign", "--controllers", "mhe-mpc", "--winds", "calm", "--trials", "2",
                   "--time-limit", "12", "--jobs", "2", "--mismatch", "severe")  # fmt: skip
    assert report["mismatch"]["name"] == "severe"
    nominal = next(
        r for r in local_runs[1]["rows"] if (r["controller"], r["wind"]) == ("mhe-mpc", "calm")
    )  # noqa: E501
    mismatched = report["rows"][0]
    assert mismatched["seeds"] == nominal["seeds"]
    assert mismatched["final_y_m"] != nominal["final_y_m"], "the plant differs from the model"


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (("--trials", "0"), "--trials must be at least 1"),
        (("--controllers", "pid,bogus"), "--controllers: unknown 'bogus'"),
        (("--winds", "hurricane"), "--winds: unknown wind scenario 'hurricane'"),
        (("--wind-file", "/nonexistent/w.toml"), "--wind-file: no wind file"),
        (("--mismatch", "wobbly"), "unknown mismatch 'wobbly'"),
        (("--jobs", "0"), "--jobs must be at least 1"),
        (("--figures", "/proc/no/such"), "--figures /proc/no/such: cannot create"),
    ],
)
def test_bad_campaign_input_is_refused_before_any_flight(args, words):
    result = _rgblimp("campaign", *args, timeout=60)
    assert result.returncode == 2, result.stderr
    assert words in result.stderr and "Traceback" not in result.stderr


def test_report_judges_a_lockstep_log_as_the_campaign_judges_the_flight(tmp_path):
    log = tmp_path / "flight.mcap"
    fly = _rgblimp("fly", "--lockstep", "--wind", "crosswind-1.0", "--log", str(log), "--json")
    assert fly.returncode == 0, fly.stderr
    flown = json.loads(fly.stdout)
    report = _json("report", str(log), "--wind", "crosswind-1.0", "--figures", str(tmp_path / "f"))
    m = report["metrics"]
    assert report["source"] == "truth" and report["exit_reason"] == flown["exit_reason"]
    # The same judge on the same samples, to the nine digits the log keeps (flight_log.py).
    assert m["final_y_m"] == pytest.approx(flown["metrics"]["final_y_m"], rel=1e-8, abs=1e-12)
    assert m["rmse_y_m"] == pytest.approx(flown["metrics"]["rmse_y_m"], rel=1e-8, abs=1e-12)
    assert m["crmse_y_m"] == pytest.approx(flown["metrics"]["crmse_y_m"], rel=1e-8, abs=1e-9)
    assert m["wind_est_err_mps"] is not None and m["wind_probe_x_m"] == 3.0
    assert len(report["figures"]) == 3 and all(
        Path(p).stat().st_size > 0 for p in report["figures"]
    )


def test_report_refuses_what_is_not_a_flight_log(tmp_path):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    for path, words in ((junk, "not an MCAP flight log"), (tmp_path / "no.mcap", "no such")):
        result = _rgblimp("report", str(path), timeout=60)
        assert result.returncode == 2 and words in result.stderr, result.stderr


def test_bench_campaign_times_each_executor_and_checks_their_rows_agree():
    report = _json("bench-campaign", "--trials", "1", "--controllers", "pid", "--jobs", "1,2",
                   "--dask-workers", "2")  # fmt: skip
    assert report["flights"] == 5 and report["cpus"] >= 1
    runs = report["runs"]
    assert [r["executor"] for r in runs] == ["in-process", "local x2", "dask local cluster x2"]
    assert all(r["same_rows"] for r in runs), runs
    assert runs[0]["speedup_vs_first"] == 1.0
    for r in runs:
        assert r["elapsed_s"] > 0 and r["flights_per_s"] == pytest.approx(5 / r["elapsed_s"])


def test_progress_goes_to_stderr_when_asked_and_json_stays_clean():
    result = _rgblimp("campaign", "--controllers", "pid", "--winds", "calm", "--trials", "2",
                      "--jobs", "1", "--progress", "--json")  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "flights" in result.stderr and "2/2" in result.stderr, result.stderr
    assert json.loads(result.stdout)["flights"] == 2


def test_fly_lockstep_reads_a_wind_file_like_the_campaign(tmp_path):
    wind = tmp_path / "fan.toml"
    wind.write_text('[[fan]]\nspeed_mps = 1.0\nsite = "crosswind"\n')
    named = _json("fly", "--lockstep", "--wind", "crosswind-1.0")
    filed = _json("fly", "--lockstep", "--wind-file", str(wind))
    assert filed["wind"] == str(wind)
    assert filed["track"] == named["track"] and filed["metrics"] == named["metrics"]
    both = _rgblimp("fly", "--lockstep", "--wind", "calm", "--wind-file", str(wind))
    assert both.returncode == 2 and "not both" in both.stderr
