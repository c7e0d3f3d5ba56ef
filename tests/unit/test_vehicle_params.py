"""Vehicle parameter sets load, and a typo in one is reported with the file and key."""

from __future__ import annotations

import pytest

from station.common.settings import SettingsError
from station.params.vehicle import GF_TO_N, available_vehicles, load_vehicle, vehicle_path


def test_both_shipped_vehicles_load_with_their_actuation():
    assert {"rgblimp", "rgblimp-q"} <= set(available_vehicles())
    q = load_vehicle("rgblimp-q")
    assert q.arm is not None and q.gondola is None
    assert q.arm.cable_distance_m == pytest.approx(0.040)
    assert q.mass.hull_mass_kg + q.mass.moving_mass_kg - q.mass.buoyancy_kg == pytest.approx(0.0067)
    original = load_vehicle("rgblimp")
    assert original.gondola is not None and original.arm is None
    assert original.aero.drag[0] == pytest.approx(0.2425)


def test_input_bounds_are_si():
    lo, hi = load_vehicle("rgblimp-q").input_bounds_si()
    assert lo == pytest.approx((1 * GF_TO_N, -0.045, -0.045))
    assert hi == pytest.approx((15 * GF_TO_N, 0.045, 0.045))


def _edited(tmp_path, old: str, new: str):
    text = vehicle_path("rgblimp-q").read_text()
    assert old in text
    path = tmp_path / "edited.toml"
    path.write_text(text.replace(old, new, 1))
    return path


def test_unknown_key_is_named_with_the_file(tmp_path):
    path = _edited(tmp_path, "hull_mass_kg =", "hull_mas_kg =")
    with pytest.raises(SettingsError) as err:
        load_vehicle(path)
    assert str(path) in str(err.value) and "mass.hull_mas_kg" in str(err.value)


def test_missing_key_is_named(tmp_path):
    path = _edited(tmp_path, "reference_area_m2 = 0.25", "")
    with pytest.raises(SettingsError, match="missing key 'aero.reference_area_m2'"):
        load_vehicle(path)


def test_wrong_shape_is_named(tmp_path):
    path = _edited(tmp_path, "hull_com_m = [-0.03, 0.0, 0.06]", "hull_com_m = [-0.03, 0.0]")
    with pytest.raises(SettingsError, match=r"mass.hull_com_m.*3 values, got 2"):
        load_vehicle(path)


def test_wrong_type_is_named(tmp_path):
    path = _edited(tmp_path, "buoyancy_kg = 0.1942", 'buoyancy_kg = "heavy"')
    with pytest.raises(SettingsError, match=r"mass.buoyancy_kg.*expected a number"):
        load_vehicle(path)


def test_corrupt_toml_and_missing_file_are_user_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    with pytest.raises(SettingsError, match="not valid TOML"):
        load_vehicle(bad)
    with pytest.raises(SettingsError, match="no such file"):
        load_vehicle(tmp_path / "absent.toml")
    with pytest.raises(SettingsError, match="unknown vehicle 'blimpy'"):
        load_vehicle("blimpy")


def test_two_actuation_tables_are_refused(tmp_path):
    original = vehicle_path("rgblimp").read_text()
    gondola = original[original.index("[gondola]") : original.index("[actuators]")]
    path = tmp_path / "both.toml"
    path.write_text(vehicle_path("rgblimp-q").read_text() + "\n" + gondola)
    with pytest.raises(SettingsError, match="exactly one of the tables"):
        load_vehicle(path)
