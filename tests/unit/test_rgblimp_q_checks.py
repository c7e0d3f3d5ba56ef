"""MODEL.md's checks of the rgblimp-q parameter set, flown with the plant (F = 10 gf).

q = 0: V ≈ 1.0 m/s, α ≈ 4°, slight climb; δx = +15 mm levels it; δy = +15 mm: roll ≈ 7°,
yaw rate ≈ 17°/s; δy = +30 mm: roll ≈ 12°, ≈ 28°/s.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_protocol.units import GF_TO_N
from sim_device.actuators import IDEAL_ACTUATORS
from sim_device.dynamics import air_data, rotation_body_to_ned
from sim_device.plant import Plant
from station.params.vehicle import load_vehicle

DT_S = 0.05


def _trim(delta_x_m: float, delta_y_m: float) -> dict[str, float]:
    """Fly 40 s open loop; average the last 10 s."""
    x0 = np.zeros(12)
    x0[2] = -1.5
    x0[6] = 1.0
    plant = Plant(
        load_vehicle("rgblimp-q"),
        x0,
        u0=[10 * GF_TO_N, delta_x_m, delta_y_m],
        actuator_params=IDEAL_ACTUATORS,
        max_substep_s=DT_S,
    )
    states = np.array([plant.step(DT_S) for _ in range(int(40 / DT_S))])[-int(10 / DT_S) :]
    _, alpha, _ = air_data(states[-1, 6:9])
    climb = [-(rotation_body_to_ned(s[3:6]) @ s[6:9])[2] for s in states]
    t = np.arange(len(states)) * DT_S
    result = {
        "speed_mps": float(np.mean(np.linalg.norm(states[:, 6:9], axis=1))),
        "alpha_deg": math.degrees(alpha),
        "climb_mps": float(np.mean(climb)),
        "roll_deg": math.degrees(float(np.mean(states[:, 3]))),
        "yaw_rate_dps": math.degrees(float(np.polyfit(t, states[:, 5], 1)[0])),
    }
    print(f"rgblimp-q, F = 10 gf, dx = {delta_x_m * 1e3:+.0f} mm, dy = {delta_y_m * 1e3:+.0f} mm:")
    print("  " + ", ".join(f"{k} {v:.3f}" for k, v in result.items()))
    return result


def test_neutral_arm_flies_about_1_m_s_at_about_4_deg_climbing_slightly():
    r = _trim(0.0, 0.0)
    assert r["speed_mps"] == pytest.approx(1.0, abs=0.1)
    assert r["alpha_deg"] == pytest.approx(4.0, abs=1.0)
    assert 0.01 < r["climb_mps"] < 0.15
    assert abs(r["roll_deg"]) < 1.0 and abs(r["yaw_rate_dps"]) < 2.0


def test_mass_forward_15_mm_levels_the_flight():
    neutral, forward = _trim(0.0, 0.0), _trim(0.015, 0.0)
    assert abs(forward["climb_mps"]) < 0.02 < neutral["climb_mps"]


@pytest.mark.parametrize(
    ("delta_y_mm", "roll_deg", "yaw_rate_dps"), [(15.0, 7.0, 17.0), (30.0, 12.0, 28.0)]
)
def test_mass_sideways_rolls_and_turns(delta_y_mm, roll_deg, yaw_rate_dps):
    r = _trim(0.0, delta_y_mm * 1e-3)
    assert r["roll_deg"] == pytest.approx(roll_deg, abs=1.0)
    assert r["yaw_rate_dps"] == pytest.approx(yaw_rate_dps, rel=0.1)
    mirrored = _trim(0.0, -delta_y_mm * 1e-3)
    assert mirrored["roll_deg"] < -roll_deg + 1.5 and mirrored["yaw_rate_dps"] < 0
