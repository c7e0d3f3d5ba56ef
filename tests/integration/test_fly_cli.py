"""`rgblimp fly --lockstep` (the simulated-time path of the README's main job) and fly's errors."""

from __future__ import annotations

import json
import os

from tests.integration.cli import rgblimp


def test_fly_prints_a_track_that_moves_forward():
    result = rgblimp("fly", "--lockstep", "--duration", "4", "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    # The same default as the real-time flight: MHE-MPC (this machine has a C compiler).
    assert report["vehicle"] == "rgblimp-q" and report["controller"] == "mhe-mpc"
    track = report["track"]
    assert track[0]["t_s"] == 0.0 and track[-1]["t_s"] == 4.0
    assert track[-1]["x_m"] > 1.5, "at about 1 m/s the blimp covers well over 1.5 m in 4 s"
    assert abs(track[-1]["y_m"]) < 0.2
    assert report["exit_reason"] == "time-limit"


def test_fly_text_output_names_where_it_ended():
    result = rgblimp("fly", "--lockstep", "--duration", "2")
    assert result.returncode == 0, result.stderr
    assert "ended after 2.0 s" in result.stdout and "x = " in result.stdout


def test_fly_bad_input_is_a_clear_error_without_traceback():
    for mode in ("--lockstep", "--no-dashboard"):  # lockstep, and the real-time default
        result = rgblimp("fly", mode, "--wind", "hurricane")
        assert result.returncode == 2
        assert "hurricane" in result.stderr and "Traceback" not in result.stderr
        result = rgblimp("fly", mode, "--vehicle", "rgblimp")
        assert result.returncode == 2 and "continuum arm" in result.stderr


def test_a_lockstep_flight_writes_the_same_flight_log_as_the_station(tmp_path):
    from station.runtime.flight_log import read_log

    log = tmp_path / "lockstep.mcap"
    result = rgblimp("fly", "--lockstep", "--controller", "pid", "--log", str(log), "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    records = read_log(log)
    counts = report["station"]["counters"]["log records"]
    assert {topic: len(r) for topic, r in records.items() if r} == counts
    assert counts["/command"] == report["station"]["counters"]["setpoints sent"]
    assert counts["/mocap"] == report["station"]["counters"]["mocap frames"]
    phases = {r["phase"] for r in records["/command"]}
    assert phases == {"armed", "takeoff", "control"}
    assert records["/events"][-1]["text"] == "flight over: arena-end"
    control = [r for r in records["/command"] if r["phase"] == "control"]
    assert all("proposal" in r and "thrust_gf" in r for r in control)
    assert {r["controller_status"] for r in control} == {"ok"}  # the PID's, every tick


def test_a_lockstep_flight_on_a_full_disk_is_refused_before_it_flies():
    result = rgblimp("fly", "--lockstep", "--controller", "pid", "--log", "/dev/full")
    assert result.returncode == 2, result.stderr
    assert "the flight log /dev/full cannot be written: No space left on device" in result.stderr
    assert "x = " not in result.stdout


def test_real_time_only_options_are_refused_in_lockstep(tmp_path):
    result = rgblimp("fly", "--lockstep", "--manual")
    assert result.returncode == 2 and "--manual needs the real-time flight" in result.stderr
    faults = tmp_path / "faults.toml"
    faults.write_text("reboot_at_s = [1.0]\n")
    result = rgblimp("fly", "--lockstep", "--faults", str(faults))
    assert result.returncode == 2 and "--faults needs the real-time flight" in result.stderr


def test_a_bad_faults_file_is_refused_before_the_emulator_starts(tmp_path):
    faults = tmp_path / "faults.toml"
    faults.write_text("[uplink]\nloss_percent = 200\n")
    result = rgblimp("fly", "--no-dashboard", "--faults", str(faults))
    assert result.returncode == 2 and f"--faults {faults}" in result.stderr, result.stderr
    assert "loss_percent" in result.stderr and "Traceback" not in result.stderr
    result = rgblimp("fly", "--no-dashboard", "--faults", str(tmp_path / "absent.toml"))
    assert result.returncode == 2 and "no such file" in result.stderr, result.stderr


def test_fly_says_it_compiles_the_solvers_only_while_the_cache_is_cold(tmp_path):
    env = {**os.environ, "RGBLIMP_CACHE_DIR": str(tmp_path / "cache")}  # empty: one cold build
    args = ("fly", "--lockstep", "--duration", "1.2", "--controller", "mhe-mpc", "--json")
    cold = rgblimp(*args, env=env)
    assert cold.returncode == 0, cold.stderr
    assert cold.stderr.count("compiling") == 1, cold.stderr
    assert json.loads(cold.stdout)["controller"] == "mhe-mpc"  # the notice stays off the JSON

    warm = rgblimp(*args, env=env)
    assert warm.returncode == 0, warm.stderr
    assert "compiling" not in warm.stderr + warm.stdout, warm.stderr


def test_a_labs_arena_file_sets_the_limits_the_core_flies_by(tmp_path):
    from station.params.arena import arenas_dir

    arena = tmp_path / "narrow.toml"
    arena.write_text(
        (arenas_dir() / "paper.toml")
        .read_text()
        .replace("lateral_limit_m = 2.0", "lateral_limit_m = 0.5")
    )
    result = rgblimp(
        "fly", "--lockstep", "--controller", "open-loop", "--wind", "uniform:0,0.8,0",
        "--arena", str(arena), "--json",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["exit_reason"] == "lateral-limit"
    assert report["station"]["state"] == "ABORTED" and "0.5 m" in report["station"]["abort_reason"]
    assert 0.5 <= report["track"][-1]["y_m"] < 0.6
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 'x'\n")
    result = rgblimp("fly", "--lockstep", "--arena", str(bad))
    assert (
        result.returncode == 2 and "bad.toml" in result.stderr and "Traceback" not in result.stderr
    )
