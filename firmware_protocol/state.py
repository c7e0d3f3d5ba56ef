"""The vehicle's 12 states, as every part lays them out (MODEL.md, "State").

    x = [p_ned_m (3), euler_rad (3), v_body_mps (3), omega_body_radps (3)]

The controller's CasADi model (station/model/dynamics.py), the plant (sim_device/dynamics.py),
the estimators, the controllers and the ground-truth stream (truth_wire.py: one key per slice)
index the state through these names, never through raw numbers. Standard library only: both the
station and the emulator import it.
"""

from __future__ import annotations

STATE_SIZE = 12

P_NED = slice(0, 3)
"""Position of the centre of buoyancy in the arena, NED (x north = along the arena, y east =
the lateral offset, z down), metres."""
EULER = slice(3, 6)
"""Roll φ, pitch θ, yaw ψ (ZYX, body FRD relative to NED), radians."""
V_BODY = slice(6, 9)
"""Velocity relative to the ground in the body frame (FRD: u forward, v right, w down), m/s."""
OMEGA_BODY = slice(9, 12)
"""Angular rate in the body frame (p, q, r), rad/s."""
POSE = slice(0, 6)
"""What motion capture measures: position and attitude."""

NORTH, EAST, DOWN = 0, 1, 2
"""Components of P_NED: along the arena (x), the lateral offset (y), down (z = −altitude)."""
ROLL, PITCH, YAW = 3, 4, 5
SURGE, SWAY, HEAVE = 6, 7, 8
"""Components of V_BODY: forward u, rightward v, downward w."""
ROLL_RATE, PITCH_RATE, YAW_RATE = 9, 10, 11
