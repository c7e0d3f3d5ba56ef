"""The campaign's pieces (station/experiments/campaign.py, series.py, station/params/mismatch.py):
seeds, trial variation, the figures of merit, aggregation, the claims and model mismatch."""

from __future__ import annotations

import math

import numpy as np
import pytest

from station.common.settings import SettingsError
from station.experiments import campaign as c
from station.experiments.series import FlightSeries, trial_metrics
from station.params.mismatch import load_mismatch, presets
from station.params.vehicle import load_vehicle

PARAMS = load_vehicle("rgblimp-q")


def _series(y: np.ndarray, x: np.ndarray | None = None, wind_hat=None, wind_true=None, dt=0.025):
    k = len(y)
    x = np.linspace(0.0, 6.0, k) if x is None else x
    p = np.column_stack([x, y, np.full(k, -1.5)])
    euler = np.zeros((k, 3))
    euler[:, 2] = np.radians(np.linspace(0.0, 2.0, k))
    return FlightSeries(
        t_s=np.arange(k) * dt, p_ned_m=p, euler_rad=euler,
        wind_hat_ned_mps=np.zeros((k, 3)) if wind_hat is None else wind_hat,
        u_si=np.zeros((k, 3)), controlled=np.arange(k) >= 40, exit_reason="arena-end",
        wind_true_ned_mps=wind_true,
    )  # fmt: skip


def _outcome(controller: str, wind: str, trial: int, series: FlightSeries) -> c.TrialOutcome:
    spec = c.TrialSpec(controller, wind, trial, c.trial_seed(0, wind, trial))
    return c.TrialOutcome(spec, series, series.exit_reason, 0, 0)


def test_trial_seeds_pair_the_controllers_and_differ_between_trials_and_winds():
    specs = c.plan(["pid", "mhe-mpc"], ["calm", "crosswind-1.0"], 3, seed=5)
    assert len(specs) == 12
    seeds = {(s.wind, s.trial): set() for s in specs}
    for s in specs:
        seeds[(s.wind, s.trial)].add(s.seed)
    assert all(len(v) == 1 for v in seeds.values()), "one seed per (wind, trial), any controller"
    assert len({next(iter(v)) for v in seeds.values()}) == 6
    assert c.trial_seed(5, "calm", 0) == c.trial_seed(5, "calm", 0) != c.trial_seed(6, "calm", 0)


def test_release_jitter_is_drawn_from_the_seed_and_can_be_turned_off():
    spec = c.TrialSpec("pid", "calm", 0, 1234)
    a, b = c.settings_of(spec, PARAMS), c.settings_of(spec, PARAMS)
    other = c.settings_of(c.TrialSpec("pid", "calm", 1, 99), PARAMS)
    assert (a.release_east_m, a.release_yaw_rad) == (b.release_east_m, b.release_yaw_rad)
    assert a.release_east_m != other.release_east_m
    assert 0 < abs(a.release_east_m) < 0.1 and abs(math.degrees(a.release_yaw_rad)) < 5
    still = c.settings_of(c.TrialSpec("pid", "calm", 0, 1234, variation=c.Variation(0, 0, 0)),
                          PARAMS)  # fmt: skip
    assert still.release_east_m == 0 and still.release_yaw_rad == 0
    assert still.start_altitude_m == 1.5 and a.start_altitude_m != 1.5
    assert a.plant_params is None


def test_trial_metrics_final_y_rmse_and_a_corridor_exit():
    y = np.concatenate([np.zeros(100), np.linspace(0.0, 2.5, 100)])
    m = trial_metrics(_series(y), window_s=2.0, lateral_limit_m=2.0, probe_x_m=3.0)
    assert m.final_y_m == pytest.approx(2.5)
    assert m.rmse_y_m == pytest.approx(math.sqrt(np.mean(y**2)))
    assert m.corridor_exit and m.exit_x_m is not None
    first = int(np.flatnonzero(np.abs(y) >= 2.0)[0])
    assert m.exit_x_m == pytest.approx(np.linspace(0, 6, 200)[first])
    # The window (2 s = 81 ticks) was flown before the exit: its cRMSE counts.
    assert m.crmse_y_m == pytest.approx(0.0)
    late = trial_metrics(_series(y), window_s=4.9, lateral_limit_m=2.0, probe_x_m=3.0)
    assert late.crmse_y_m is None and late.crmse_psi_deg is None, "left before the window ended"


def test_crmse_sums_the_running_rmse_over_the_window_only():
    y = np.full(200, 0.1)
    m = trial_metrics(_series(y), window_s=1.0, lateral_limit_m=2.0, probe_x_m=3.0)
    assert m.crmse_y_m == pytest.approx(0.1 * 41)  # ticks 0..40 at 25 ms
    short = trial_metrics(_series(y[:30]), window_s=1.0, lateral_limit_m=2.0, probe_x_m=3.0)
    assert short.crmse_y_m is None


def test_the_wind_probe_averages_estimate_and_truth_near_x0():
    k = 241
    x = np.linspace(0.0, 6.0, k)
    hat = np.zeros((k, 3))
    true = np.zeros((k, 3))
    near = np.abs(x - 3.0) <= 0.25
    hat[near, 1], true[near, 1] = 0.6, 0.8
    m = trial_metrics(_series(np.zeros(k), x, hat, true), window_s=1.0, lateral_limit_m=2.0,
                      probe_x_m=3.0)  # fmt: skip
    assert m.wind_est_ned_mps == pytest.approx((0.0, 0.6, 0.0))
    assert m.wind_true_ned_mps == pytest.approx((0.0, 0.8, 0.0))
    assert m.wind_est_err_mps == pytest.approx(0.2)
    assert m.probe_altitude_m == pytest.approx(1.5)
    no_truth = trial_metrics(_series(np.zeros(k), x, hat), window_s=1.0, lateral_limit_m=2.0,
                             probe_x_m=3.0)  # fmt: skip
    assert no_truth.wind_est_err_mps is None and no_truth.wind_est_ned_mps is not None


def test_rows_share_a_window_count_exits_as_failures_and_keep_every_trials_final_y():
    good = [_series(np.full(n, 0.2)) for n in (300, 280)]
    exits = _series(np.linspace(0.0, 2.2, 150))  # leaves the corridor after 3.4 s
    outcomes = [
        _outcome("pid", "crosswind-1.0", 0, good[0]),
        _outcome("pid", "crosswind-1.0", 1, exits),
        _outcome("mhe-mpc", "crosswind-1.0", 0, good[1]),
        _outcome("mhe-mpc", "crosswind-1.0", 1, _series(np.full(290, 0.1))),
    ]
    rows = c.campaign_rows(outcomes)
    assert [r["controller"] for r in rows] == ["pid", "mhe-mpc"]
    window = (280 - 1) * 0.025  # the shortest flight that stayed in the corridor
    assert all(r["crmse_window_s"] == pytest.approx(window) for r in rows)
    pid, mpc = rows
    for key in ("controller", "wind", "trials", "final_y_m", "final_y_mean_m", "final_y_std_m",
                "rmse_y_m", "rmse_psi_deg", "crmse_y_m", "crmse_psi_deg", "corridor_exits",
                "wind_est_err_mps"):  # fmt: skip
        assert key in pid, key
    assert pid["final_y_m"] == pytest.approx([0.2, 2.2]) and pid["corridor_exits"] == 1
    assert pid["crmse_trials"] == 1 and pid["crmse_y_m"] == pytest.approx(0.2 * 280)
    assert pid["final_y_std_m"] == pytest.approx(np.std([0.2, 2.2], ddof=1))
    assert pid["wind_est_err_mps"] is None, "the PID has no wind estimator"
    assert mpc["corridor_exits"] == 0 and mpc["crmse_trials"] == 2
    assert mpc["paper"] == {"final_y_m": 0.31, "wind_est_mps": 0.9}
    claims = [x for x in c.claims(rows) if x["claim"].startswith("MHE-MPC")]
    assert claims[0]["wind"] == "headwind-1.0" and claims[0]["holds"] is None, "no rows there"
    claim = claims[1]
    ratio = mpc["crmse_y_m"] / pid["crmse_y_m"]
    assert claim["figures"]["ratio"] == pytest.approx(ratio) and claim["holds"] == (ratio <= 0.5)


def test_the_mismatch_presets_perturb_the_plant_and_keep_a_valid_vehicle():
    assert {"mild", "severe"} <= set(presets())
    assert load_mismatch("none", PARAMS) is None
    severe = load_mismatch("severe", PARAMS)
    assert severe is not None
    plant = severe.apply(PARAMS)
    assert plant.aero.drag == pytest.approx(tuple(1.25 * v for v in PARAMS.aero.drag))
    assert plant.mass.hull_com_m[2] == pytest.approx(PARAMS.mass.hull_com_m[2] + 0.01)
    assert plant.actuators.thrust_time_constant_s == pytest.approx(0.2)
    assert plant.name == "rgblimp-q+severe" and PARAMS.aero.drag[0] == 0.59


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ('[scale]\n"aero.dragg" = 1.1\n', "unknown parameter 'aero.dragg'"),
        ('[scale]\n"aero.drag" = [1.0, 2.0]\n', "needs one number or 3"),
        ('[scale]\n"mass.buoyancy_kg" = -1.0\n', "not valid"),
        ('[scale]\n"aero.drag" = "big"\n', "finite numbers"),
        ('[shift]\n"aero.drag" = 1.0\n', "unknown key 'shift'"),
    ],
)
def test_a_bad_mismatch_file_is_refused_naming_the_key(tmp_path, text, words):
    path = tmp_path / "m.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(SettingsError) as info:
        load_mismatch(str(path), PARAMS)
    assert words in str(info.value) and str(path) in str(info.value)
    with pytest.raises(SettingsError, match="unknown mismatch 'wobbly'"):
        load_mismatch("wobbly", PARAMS)


def test_a_worker_builds_each_controller_once_and_reuse_flies_the_same_flight():
    """The per-process solver cache must not carry one flight into the next: fly A, then B, then
    A again with the same (reused) solvers, and A is the same flight, bit for bit."""
    c._PAIRS.clear()
    before = c.builds
    a = c.TrialSpec("mhe-mpc", "crosswind-1.0", 0, 11, time_limit_s=4.0)
    b = c.TrialSpec("mhe-mpc", "headwind-1.0", 1, 12, time_limit_s=4.0)
    first = c.fly_trial(a)
    c.fly_trial(b)
    again = c.fly_trial(a)
    assert c.builds - before == 1
    assert np.array_equal(first.series.p_ned_m, again.series.p_ned_m)
    assert np.array_equal(first.series.u_si, again.series.u_si)
    assert np.array_equal(first.series.wind_hat_ned_mps, again.series.wind_hat_ned_mps)
