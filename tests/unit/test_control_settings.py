"""Estimation/control settings from TOML (strict) and the registry's stable names."""

from __future__ import annotations

import pytest

from station.common.errors import UserError
from station.common.settings import SettingsError
from station.control.mpc import Mpc
from station.estimation.mhe import Mhe
from station.flight.catalogue import (
    CONTROLLERS,
    ESTIMATORS,
    load_control_settings,
    make_controller,
    make_estimator,
)
from station.params.vehicle import load_vehicle


def test_a_partial_file_keeps_the_paper_defaults(tmp_path):
    path = tmp_path / "control.toml"
    path.write_text(
        '[mpc]\nthrust_mode = "paper"\nweight_units = "gf-mm"\n'
        "[mpc.solver]\nsqp_iterations = 2\n"
        '[mhe]\npose_weight_units = "si"\n[mhe.solver]\nbackend = "dompc"\n'
    )
    s = load_control_settings(path)
    assert s.mpc.thrust_mode == "paper" and s.mpc.weight_units == "gf-mm"
    assert s.mpc.solver.sqp_iterations == 2 and s.mpc.solver.backend == "fast"
    assert s.mpc.state_weights == (0, 10, 10, 0, 0, 100, 0, 0, 0, 5, 5, 5)
    assert s.mhe.solver.backend == "dompc" and s.mhe.pose_weight == 5.0


def test_the_track_objective_and_its_crab_limit_from_the_mpc_table(tmp_path):
    path = tmp_path / "control.toml"
    path.write_text('[mpc]\nobjective = "track"\nmax_crab_deg = 20.0\n')
    s = load_control_settings(path)
    assert s.mpc.objective == "track" and s.mpc.max_crab_deg == 20.0
    assert s.mpc.track_lookahead_m == 2.0


@pytest.mark.parametrize(
    "text, key",
    [
        ("[mpc]\nthrust_mode = 'more'\n", "mpc.thrust_mode"),
        ("[mpc]\nhorizon = 20.5\n", "mpc.horizon"),
        ("[mhe.solver]\nbackend = 'acados'\n", "mhe.solver.backend"),
        ("[mhe]\npose_wieght = 5\n", "mhe.pose_wieght"),
        ("[mpc]\nobjective = 'line'\n", "mpc.objective"),
    ],
)
def test_bad_values_name_the_key(tmp_path, text, key):
    path = tmp_path / "control.toml"
    path.write_text(text)
    with pytest.raises(SettingsError, match=key.replace(".", r"\.")):
        load_control_settings(path)


def test_registry_builds_each_name_with_its_back_end():
    params = load_vehicle("rgblimp-q")
    for name in ESTIMATORS:
        est = make_estimator(name, params)
        assert isinstance(est, Mhe) and est.settings.solver.backend == name.split("-")[1]
    for name in CONTROLLERS:
        ctl = make_controller(name, params)
        assert isinstance(ctl, Mpc) and ctl.settings.solver.backend == name.split("-")[1]
    with pytest.raises(UserError, match="mpc-fast"):
        make_controller("mpc-quick", params)
