"""The units the wire carries and their one conversion to SI.

The protocol (Setpoint, Telemetry) carries thrust in gram-force and the moving mass's offsets in
millimetres, as the firmware and the paper state them; the station and the plant work in SI
(N, m). Every conversion between the two goes through these functions, at the boundary where a
value enters or leaves the wire (DESIGN.md example 6).
"""

from __future__ import annotations

GF_TO_N = 9.8e-3
"""1 gram-force in newtons, as the paper and ABNODE use it (g = 9.8)."""
MM_TO_M = 1e-3


def arm_si_from_wire(
    thrust_gf: float, delta_x_mm: float, delta_y_mm: float
) -> tuple[float, float, float]:
    """(F N, δx m, δy m) of an arm command or report in the wire's units (gf, mm, mm)."""
    return thrust_gf * GF_TO_N, delta_x_mm * MM_TO_M, delta_y_mm * MM_TO_M


def arm_wire_from_si(
    thrust_n: float, delta_x_m: float, delta_y_m: float
) -> tuple[float, float, float]:
    """(thrust_gf, delta_x_mm, delta_y_mm) of an SI arm command [F N, δx m, δy m]."""
    return float(thrust_n) / GF_TO_N, float(delta_x_m) / MM_TO_M, float(delta_y_m) / MM_TO_M
