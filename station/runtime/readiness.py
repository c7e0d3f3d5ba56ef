"""Readiness of the vehicle itself: a fresh pose, on the releaser, at a plausible altitude, with
a charged battery. Pure and clock-free (ages are passed in, in seconds).

The rates (station/runtime/flight_state.py) say the links are alive; these rules say the
vehicle is where a flight can start from. A station whose vehicle was aborted mid-glide and
reset is connected, every rate in band, and the blimp lies on the floor 3 m down the arena: it
must not be READY, and the reason says where the blimp is and where it should be.

    rules = ReadinessRules.of(arena, vehicle_params)
    reasons = vehicle_reasons(VehicleCheck(pose_ned, pose_age_s, battery_v), rules)

The release pose is the arena file's (`[release]`: x = y = 0, `altitude_m` up, `heading_deg`
from +x) and so are its tolerances (`ready_tolerance_m`, `ready_heading_tolerance_deg`); the
plausible altitudes are the arena's (`limits.below_floor_m` to `limits.ceiling_m`); the battery
threshold is the vehicle file's (`[battery] min_ready_v`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from station.params.arena import Arena, paper_arena
from station.params.vehicle import Battery

POSE_MAX_AGE_S = 0.25
"""A pose older than this is not fresh: 15 frames of a 60 Hz stream (a marker occluded, the
mocap PC stalled), far beyond the jitter of a live stream, well under the second after which
the mocap rate itself falls out of its band."""


@dataclass(frozen=True)
class ReadinessRules:
    """Where the vehicle must be, and how charged, for the station to be READY."""

    release_p_ned_m: tuple[float, float, float] = paper_arena().release.position_ned_m
    release_psi_rad: float = 0.0
    tolerance_m: float = paper_arena().release.ready_tolerance_m
    heading_tolerance_rad: float = math.radians(paper_arena().release.ready_heading_tolerance_deg)
    altitude_range_m: tuple[float, float] = (
        paper_arena().limits.below_floor_m,
        paper_arena().limits.ceiling_m,
    )
    min_battery_v: float = Battery().min_ready_v
    pose_max_age_s: float = POSE_MAX_AGE_S

    @classmethod
    def of(cls, arena: Arena, battery: Battery) -> ReadinessRules:
        r = arena.release
        return cls(
            release_p_ned_m=r.position_ned_m,
            release_psi_rad=math.radians(r.heading_deg),
            tolerance_m=r.ready_tolerance_m,
            heading_tolerance_rad=math.radians(r.ready_heading_tolerance_deg),
            altitude_range_m=(arena.limits.below_floor_m, arena.limits.ceiling_m),
            min_battery_v=battery.min_ready_v,
        )


@dataclass(frozen=True)
class VehicleCheck:
    """What the station knows of the vehicle this tick."""

    pose_ned: tuple[float, ...] | None
    """[x, y, z NED m, φ, θ, ψ rad] of the newest mocap frame, None before the first."""
    pose_age_s: float
    """Since that frame arrived (inf before the first)."""
    battery_v: float | None
    """The device's last reported battery voltage (None before the first Telemetry)."""


def _wrap(angle_rad: float) -> float:
    return (angle_rad + math.pi) % (2 * math.pi) - math.pi


def vehicle_reasons(check: VehicleCheck, rules: ReadinessRules) -> list[str]:
    """Why the vehicle cannot start a flight, in words; empty when it can."""
    reasons = []
    pose = check.pose_ned
    if pose is None:
        reasons.append("no pose of the vehicle yet (mocap)")
    elif not check.pose_age_s <= rules.pose_max_age_s:
        reasons.append(
            f"the pose is {check.pose_age_s:.2f} s old (fresh: under {rules.pose_max_age_s:g} s)"
        )
    else:
        x, y, z = (float(v) for v in pose[:3])
        altitude = -z
        low, high = rules.altitude_range_m
        rx, ry, rz = rules.release_p_ned_m
        off = math.dist((x, y, z), (rx, ry, rz))
        heading_off = abs(_wrap(float(pose[5]) - rules.release_psi_rad))
        if not low <= altitude <= high:
            reasons.append(
                f"altitude {altitude:.2f} m is implausible (expected {low:g} to {high:g} m):"
                " check the mocap body and its frame"
            )
        if off > rules.tolerance_m:
            reasons.append(
                f"not on the releaser: the vehicle is at x {x:+.2f}, y {y:+.2f} m,"
                f" {altitude:.2f} m up, {off:.2f} m from the release pose (x 0, y 0,"
                f" {-rz:g} m up; tolerance {rules.tolerance_m:g} m)"
            )
        elif heading_off > rules.heading_tolerance_rad:
            reasons.append(
                f"not on the releaser: heading {math.degrees(float(pose[5])):+.0f} deg,"
                f" {math.degrees(heading_off):.0f} deg off the release heading (tolerance"
                f" {math.degrees(rules.heading_tolerance_rad):.0f} deg)"
            )
    if check.battery_v is None:
        reasons.append("no battery voltage from the device yet (telemetry)")
    elif not check.battery_v >= rules.min_battery_v:
        reasons.append(
            f"battery {check.battery_v:.2f} V, below the vehicle's {rules.min_battery_v:g} V"
            " to start a flight: charge or change it"
        )
    return reasons
