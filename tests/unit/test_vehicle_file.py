"""Vehicle files written by the station (`rgblimp identify`) load back as they were written."""

from __future__ import annotations

import dataclasses

import pytest

from station.common.errors import UserError
from station.params.vehicle import ActuatorLags, load_vehicle
from station.params.vehicle_file import vehicle_toml, write_vehicle


def test_a_written_vehicle_file_loads_back_equal(tmp_path):
    for name in ("rgblimp", "rgblimp-q"):
        base = load_vehicle(name)
        aero = dataclasses.replace(base.aero, yaw_moment_m=(0.00123456789, -0.0012, -0.0936))
        params = dataclasses.replace(base, aero=aero, actuators=ActuatorLags(0.2, 0.15, 0.08))
        path = write_vehicle(params, tmp_path / f"{name}.toml", ("a header",), {"aero.drag": "x"})
        assert load_vehicle(path) == params
        assert load_vehicle(str(path)) == params
    assert "# a header" in vehicle_toml(params, ("a header",))
    with pytest.raises(UserError, match=r"\.toml"):
        write_vehicle(params, tmp_path / "vehicle.txt")
    with pytest.raises(UserError, match="cannot write"):
        write_vehicle(params, tmp_path / "missing" / "v.toml")
