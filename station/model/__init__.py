"""The controller's model of the vehicle (MODEL.md in CasADi) and the C code generation of
its functions."""

from __future__ import annotations

from station.model.codegen import CodegenError, compiled, compiler
from station.model.dynamics import NU, NW, NX, POSE_SIZE, VehicleModel

__all__ = ["CodegenError", "NU", "NW", "NX", "POSE_SIZE", "VehicleModel", "compiled", "compiler"]
