"""The PID and open-loop baselines: signs of the loops, bounds, anti-windup, bad estimates."""

from __future__ import annotations

import numpy as np
import pytest

from station.common.lifecycle import StateEstimate
from station.control.open_loop import OpenLoopController
from station.control.pid import PidController, PidSettings
from station.params.vehicle import GF_TO_N, load_vehicle

PARAMS = load_vehicle("rgblimp-q")
LOWER, UPPER = (np.array(b) for b in PARAMS.input_bounds_si())


def _estimate(y=0.0, altitude=1.5, psi=0.0, u_fwd=1.0) -> StateEstimate:
    x = np.zeros(12)
    x[1], x[2], x[5], x[6] = y, -altitude, psi, u_fwd
    return StateEstimate(x=x, wind_ned_mps=np.zeros(3))


def _fly(controller, estimate, seconds, t0=0.0, dt=0.025):
    out, t = None, t0
    for _ in range(round(seconds / dt)):
        out = controller.step(estimate, t)
        t += dt
    return out, t


def test_open_loop_is_the_papers_10_gf_and_neutral_mass():
    out = OpenLoopController(PARAMS).step(_estimate(y=1.0, psi=0.5), 3.0)
    np.testing.assert_allclose(out.u, [10 * GF_TO_N, 0.0, 0.0])
    assert out.stats.success


def test_right_of_track_turns_left_through_negative_delta_y():
    out = PidController(PARAMS).step(_estimate(y=0.5), 0.0)
    assert out.u[2] < 0
    out = PidController(PARAMS).step(_estimate(y=-0.5), 0.0)
    assert out.u[2] > 0


def test_heading_error_alone_turns_back():
    # Heading right of the reference (ψ > 0) on the track: roll left, δy < 0.
    assert PidController(PARAMS).step(_estimate(psi=0.3), 0.0).u[2] < 0


def test_too_low_pitches_up_and_adds_thrust():
    settings = PidSettings()
    out = PidController(PARAMS, settings).step(_estimate(altitude=1.2), 0.0)
    assert out.u[1] < settings.delta_x_trim_mm * 1e-3
    assert out.u[0] > settings.thrust_trim_gf * GF_TO_N
    out = PidController(PARAMS, settings).step(_estimate(altitude=1.8), 0.0)
    assert out.u[1] > settings.delta_x_trim_mm * 1e-3
    assert out.u[0] < settings.thrust_trim_gf * GF_TO_N


@pytest.mark.parametrize("y", [-50.0, -2.0, 0.3, 40.0])
@pytest.mark.parametrize("altitude", [-3.0, 1.5, 9.0])
def test_outputs_stay_within_the_input_bounds(y, altitude):
    controller = PidController(PARAMS)
    for k in range(200):
        out = controller.step(_estimate(y=y, altitude=altitude, psi=3.0 * np.sin(k)), k * 0.025)
        assert np.all(np.isfinite(out.u))
        assert np.all(out.u >= LOWER - 1e-15) and np.all(out.u <= UPPER + 1e-15)


def test_anti_windup_recovery_does_not_depend_on_how_long_it_was_saturated():
    recoveries = []
    for saturated_s in (5.0, 60.0):
        controller = PidController(PARAMS)
        _, t = _fly(controller, _estimate(y=1.5, altitude=0.5), saturated_s)
        out, _ = _fly(controller, _estimate(y=-0.1, altitude=1.6), 0.5, t0=t)
        recoveries.append(out.u)
    np.testing.assert_allclose(recoveries[0], recoveries[1], atol=1e-12)


def test_integrators_remove_a_steady_offset_on_their_own():
    settings = PidSettings()
    controller = PidController(PARAMS, settings)
    first = controller.step(_estimate(y=0.05), 0.0).u[2]
    later, _ = _fly(controller, _estimate(y=0.05), 2.0, t0=0.025)
    assert later.u[2] < first < 0  # the lateral integral keeps pushing left


def test_a_non_finite_estimate_gives_the_trim_command_and_a_status():
    controller = PidController(PARAMS)
    bad = _estimate()
    bad.x[4] = np.nan
    out = controller.step(bad, 0.0)
    assert not out.stats.success and out.stats.status == "bad estimate"
    assert np.all(np.isfinite(out.u))
    assert np.all(out.u >= LOWER) and np.all(out.u <= UPPER)


def test_pid_and_flight_settings_load_strictly_from_toml(tmp_path):
    from station.common.settings import SettingsError, load_toml
    from station.simulation.lockstep import FlightSettings

    path = tmp_path / "pid.toml"
    path.write_text("lateral_kp_rad_per_m = 0.5\nthrust_trim_gf = 9\n")
    settings = load_toml(PidSettings, path)
    assert settings.lateral_kp_rad_per_m == 0.5 and settings.thrust_trim_gf == 9.0
    path.write_text("lateral_kp = 0.5\n")
    with pytest.raises(SettingsError, match="lateral_kp"):
        load_toml(PidSettings, path)
    path.write_text(
        'wind = "crosswind-1.0"\n[mocap]\nlatency_s = 0.02\n[actuators]\nenabled = false\n'
    )
    flight = load_toml(FlightSettings, path)
    assert flight.mocap.latency_s == 0.02 and flight.mocap.rate_hz == 60.0
    assert not flight.actuators.enabled
