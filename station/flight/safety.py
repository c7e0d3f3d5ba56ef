"""The safety supervisor between the controller and the device link: clamp, veto, abort.

Pure and clock-free (times passed in). Every command the controller proposes passes
`SafetySupervisor.command`: a non-finite or malformed command, or one from a failed solve, is
vetoed and replaced by a safe command (the previous one for up to `hold_ticks` ticks, then
neutral: minimum thrust, moving mass centred); every command is clamped to the vehicle's limits.
While the pose is older than `mocap_hold_s` (a mocap gap) the core asks `hold` instead: the last
command, for the whole gap, until the pose is back or `mocap_timeout_s` aborts.
`SafetySupervisor.check` says when the flight must be aborted (|y| at the arena's lateral limit,
altitude out of its band, mocap lost, device link lost) or is over (arena end, floor). Every veto
and clamp is counted by reason, and the last one is kept in words for the dashboard.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from firmware_protocol.state import DOWN, EAST, NORTH
from station.common.lifecycle import SolveStats
from station.params.arena import Arena, paper_arena
from station.params.vehicle import VehicleParams


def _paper(name: str) -> Any:
    return field(default_factory=lambda: getattr(paper_arena().limits, name))


@dataclass(frozen=True)
class SafetyLimits:
    """The supervisor's limits; the arena's (station/params/arena.py) unless given, `of(arena)`
    for another arena's."""

    lateral_limit_m: float = _paper("lateral_limit_m")
    """The arena rule: abort when |y| reaches it."""
    arena_length_m: float = _paper("length_m")
    """The flight is over when x reaches it (math.inf: an unbounded arena)."""
    altitude_min_m: float = _paper("below_floor_m")
    """Below this the pose is nonsense (under the floor): abort."""
    altitude_max_m: float = _paper("ceiling_m")
    """The arena's ceiling: abort above it."""
    floor_m: float = _paper("landed_m")
    """At or below this altitude the vehicle has landed: the flight is over."""
    mocap_timeout_s: float = 0.5
    """A pose this old (mocap gone) aborts the flight."""
    mocap_hold_s: float = 0.1
    """A pose this old (a mocap gap: the estimate only predicts) holds the last command until a
    pose arrives or `mocap_timeout_s` aborts; shorter gaps are ridden through on the estimate."""
    link_timeout_s: float = 1.0
    hold_ticks: int = 3
    """A vetoed command repeats the previous one this many ticks, then goes neutral."""

    def __post_init__(self) -> None:
        if not (self.lateral_limit_m > 0 and self.mocap_timeout_s > 0 and self.link_timeout_s > 0):
            raise ValueError("SafetyLimits: lateral_limit_m, mocap/link timeouts must be > 0")
        if not 0 < self.mocap_hold_s < self.mocap_timeout_s:
            raise ValueError("SafetyLimits: need 0 < mocap_hold_s < mocap_timeout_s")
        if not self.altitude_min_m < self.floor_m < self.altitude_max_m:
            raise ValueError("SafetyLimits: need altitude_min_m < floor_m < altitude_max_m")

    @classmethod
    def of(cls, arena: Arena, **overrides: Any) -> SafetyLimits:
        """The limits of `arena`, with any field overridden."""
        lim = arena.limits
        values: dict[str, Any] = {
            "lateral_limit_m": lim.lateral_limit_m,
            "arena_length_m": lim.length_m,
            "altitude_min_m": lim.below_floor_m,
            "altitude_max_m": lim.ceiling_m,
            "floor_m": lim.landed_m,
        }
        return cls(**(values | overrides))


@dataclass(frozen=True)
class Verdict:
    """What `check` decided: abort (latched), end (the flight is over), or carry on (both "")."""

    abort: str = ""
    end: str = ""
    code: str = ""
    """A short name of the cause (lateral-limit, arena-end, floor, mocap-lost, ...)."""


class SafetySupervisor:
    """See the module docstring; one per flight, called from the control loop's thread."""

    def __init__(self, params: VehicleParams, limits: SafetyLimits | None = None) -> None:
        self.limits = limits or SafetyLimits()
        lower, upper = params.input_bounds_si()
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.neutral = np.array([self.lower[0], 0.0, 0.0])
        """Minimum thrust, moving mass centred."""
        self.vetoes: Counter[str] = Counter()
        self.clamps = 0
        self.last_veto = ""
        self.vetoed = False
        """Whether the last `command` call vetoed the proposal."""
        self._previous: np.ndarray | None = None
        self._held = 0

    def new_flight(self, in_force: np.ndarray | None = None) -> None:
        """Forget the last flight's command (the counts stay); `in_force`: the command acting
        at the release (the take-off thrust), which a veto of the controller's first proposal
        then holds instead of going neutral."""
        self._previous = None if in_force is None else np.array(in_force, dtype=float)
        self._held = 0
        self.vetoed = False

    def command(self, u: object, stats: SolveStats | None) -> np.ndarray:
        """The command to send for the controller's proposal `u` (SI) and its solve stats."""
        reason = ""
        try:
            proposal = np.asarray(u, dtype=float).reshape(3)
        except (TypeError, ValueError):
            proposal, reason = None, "malformed command"
        if proposal is not None and not np.all(np.isfinite(proposal)):
            reason = "non-finite command"
        elif stats is not None and not stats.success:
            reason = f"solver failed ({stats.status})"
        self.vetoed = bool(reason)
        if reason or proposal is None:  # a None proposal always has its reason
            self.vetoes[reason.split(" (")[0]] += 1
            if self._previous is not None and self._held < self.limits.hold_ticks:
                self._held += 1
                self.last_veto = f"{reason}: holding the previous command"
                return self._previous.copy()
            self.last_veto = f"{reason}: neutral command (minimum thrust, mass centred)"
            safe = self.neutral.copy()
        else:
            self._held = 0
            safe = np.clip(proposal, self.lower, self.upper)
            if not np.array_equal(safe, proposal):
                self.clamps += 1
        self._previous = safe
        return safe.copy()

    def hold(self, reason: str) -> np.ndarray:
        """The command while the controller's proposal is not to be trusted (a mocap gap): the
        last command sent (neutral if none), for as long as it lasts; counted by reason."""
        self.vetoed = True
        self.vetoes[reason.split(" (")[0]] += 1
        if self._previous is None:
            self.last_veto = f"{reason}: neutral command (minimum thrust, mass centred)"
            self._previous = self.neutral.copy()
        else:
            self.last_veto = f"{reason}: holding the previous command"
        return self._previous.copy()

    def check(self, pose_ned: np.ndarray | None, mocap_age_s: float, link_age_s: float) -> Verdict:
        """Abort or end the flight? pose = [p_ned_m, euler] (None before any mocap)."""
        lim = self.limits
        if link_age_s >= lim.link_timeout_s:
            return Verdict(
                abort=f"device link lost: nothing received for {link_age_s:.1f} s",
                code="link-lost",
            )
        if pose_ned is None or mocap_age_s >= lim.mocap_timeout_s:
            age = "never received" if not math.isfinite(mocap_age_s) else f"{mocap_age_s:.2f} s"
            return Verdict(
                abort=f"mocap lost: last pose {age} (limit {lim.mocap_timeout_s} s)",
                code="mocap-lost",
            )
        x_m, y_m, altitude_m = float(pose_ned[NORTH]), float(pose_ned[EAST]), -float(pose_ned[DOWN])
        if abs(y_m) >= lim.lateral_limit_m:
            return Verdict(
                abort=f"lateral limit: |y| = {abs(y_m):.2f} m >= {lim.lateral_limit_m} m",
                code="lateral-limit",
            )
        if not lim.altitude_min_m <= altitude_m <= lim.altitude_max_m:
            return Verdict(
                abort=f"altitude {altitude_m:.2f} m outside"
                f" {lim.altitude_min_m}-{lim.altitude_max_m} m",
                code="altitude",
            )
        if x_m >= lim.arena_length_m:
            return Verdict(end="arena-end", code="arena-end")
        if altitude_m <= lim.floor_m:
            return Verdict(end="floor", code="floor")
        return Verdict()

    def note_abort(self, reason: str) -> None:
        """Show an abort as the last thing the supervisor did (the core counts aborts)."""
        self.last_veto = reason
