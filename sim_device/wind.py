"""Wind fields for the plant: uniform wind and the paper's tower fan (a turbulent plane jet).

Every field has `wind_at(p_ned_m, t_s) -> v_w` (NED, m/s). Named scenarios match the paper's
conditions: "calm", "headwind-0.5", "headwind-1.0" (the headwind fan), "crosswind-0.5",
"crosswind-1.0" (the crosswind fan), and "uniform:vx,vy,vz". Where the fans stand is the
arena's (the station's arena file: the paper's are at (6, 0) m blowing −x and (3, −2) m blowing
+y, 1.5 m up); the caller passes them as `FanSites`, since this room cannot read the station's
files.

The fan (MODEL.md, Experiment) is a bladeless tower fan about 1 m tall with a vertical slot, so its
outflow is modelled as a plane jet: a potential core of constant speed, then a centreline speed
falling as 1/√distance; a Gaussian lateral profile whose half-width grows linearly with distance;
a vertical extent of the slot's height with soft edges that also spreads slowly. The field is
scaled so that the mean speed 2 m in front of the fan at the fan's centre height is the nominal
speed. Turbulence: a sum of random-phase sinusoids in time and space (smooth, so RK4 stays
accurate, and repeatable from a seed), scaled by the local mean speed and an intensity that grows
downstream from near-laminar at the fan. The spread rate, core length and intensities are
textbook plane-jet figures, not measurements of this fan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

NOMINAL_DISTANCE_M = 2.0
"""The nominal speed is measured this far in front of the fan (paper §V): the model's unit of a
fan's strength."""


class _FloatOps:
    """The elementary functions `FanJet._mean_speed` needs, for Python floats."""

    exp = staticmethod(math.exp)
    sqrt = staticmethod(math.sqrt)
    tanh = staticmethod(math.tanh)
    fmax = staticmethod(max)
    fmin = staticmethod(min)


_FLOAT_OPS = _FloatOps()


class WindScenarioError(ValueError):
    """An unknown or malformed wind scenario name."""


class WindField(Protocol):
    def wind_at(self, p_ned_m: np.ndarray, t_s: float) -> np.ndarray: ...


@dataclass(frozen=True)
class UniformWind:
    velocity_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if len(self.velocity_ned_mps) != 3 or not all(
            math.isfinite(c) for c in self.velocity_ned_mps
        ):
            raise WindScenarioError(
                f"uniform wind needs three finite components, got {self.velocity_ned_mps!r}"
            )

    def wind_at(self, p_ned_m: np.ndarray, t_s: float) -> np.ndarray:
        return np.array(self.velocity_ned_mps, dtype=float)


@dataclass(frozen=True, eq=False)
class FanJet:
    """A tower fan's plane jet; see the module docstring. Positions NED, metres."""

    nominal_speed_mps: float
    position_ned_m: tuple[float, float, float]
    """The fan outlet's centre."""
    direction_ned: tuple[float, float]
    """Horizontal blowing direction (unit vector, x and y)."""
    seed: int = 0
    slot_height_m: float = 1.0
    core_length_m: float = 0.6
    """Potential core: the centreline speed is constant up to here."""
    outlet_half_width_m: float = 0.15
    spread_rate: float = 0.11
    """Half-velocity half-width grows by this many metres per metre (plane jets: ≈ 0.1)."""
    vertical_spread_rate: float = 0.05
    edge_m: float = 0.15
    """Softness of the jet's top and bottom edges."""
    intensity_near: float = 0.02
    intensity_far: float = 0.25
    intensity_length_m: float = 2.5
    """Turbulence intensity rises from near to far over about this distance."""
    modes: int = 12
    _scale: float = field(init=False, repr=False)
    _phases: np.ndarray = field(init=False, repr=False)
    _freqs: np.ndarray = field(init=False, repr=False)
    _waves: np.ndarray = field(init=False, repr=False)
    _amps: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.nominal_speed_mps) and self.nominal_speed_mps >= 0):
            raise WindScenarioError(
                f"fan speed must be a finite number ≥ 0 m/s, got {self.nominal_speed_mps!r}"
            )
        dx, dy = self.direction_ned
        norm = math.hypot(dx, dy)
        if not (math.isfinite(norm) and norm > 0):
            raise WindScenarioError(f"fan direction must be a non-zero 2-vector, got {(dx, dy)}")
        object.__setattr__(self, "direction_ned", (dx / norm, dy / norm))
        rng = np.random.default_rng(self.seed)
        # Frequencies 0.1-2 Hz (log-spaced), wavenumbers for eddies of 0.3-3 m, random phases;
        # per mode and per velocity component. Amplitudes make each component unit-RMS.
        object.__setattr__(self, "_freqs", 2 * np.pi * np.geomspace(0.1, 2.0, self.modes))
        object.__setattr__(self, "_phases", rng.uniform(0, 2 * np.pi, (3, self.modes)))
        directions = rng.normal(size=(3, self.modes, 3))
        directions /= np.linalg.norm(directions, axis=2, keepdims=True)
        wavenumbers = 2 * np.pi / rng.uniform(0.3, 3.0, (3, self.modes))
        object.__setattr__(self, "_waves", directions * wavenumbers[..., None])
        object.__setattr__(self, "_amps", np.full(self.modes, math.sqrt(2.0 / self.modes)))
        reference = self._mean_speed(NOMINAL_DISTANCE_M, 0.0, 0.0)
        object.__setattr__(self, "_scale", self.nominal_speed_mps / reference)

    def _mean_speed(self, along_m, across_m, up_m, ops=None):
        """Unscaled mean jet speed (outlet centreline speed 1).

        Written once for numbers and for symbols: `ops` supplies exp, sqrt, tanh, fmax and fmin
        (default: Python floats; `casadi` itself works, so an optimiser sees exactly the plant's
        field, see `mean_wind_expression`).
        """
        ops = ops or _FLOAT_OPS
        ahead = ops.fmax(along_m, 0.0)
        centre = ops.sqrt(self.core_length_m / ops.fmax(ahead, self.core_length_m))
        half_width = self.outlet_half_width_m + self.spread_rate * ahead
        lateral = ops.exp(-math.log(2.0) * (across_m / half_width) ** 2)
        half_height = 0.5 * self.slot_height_m + self.vertical_spread_rate * ahead
        vertical = 0.5 * (
            ops.tanh((up_m + half_height) / self.edge_m)
            - ops.tanh((up_m - half_height) / self.edge_m)
        )
        # Fade in over the first 5 cm so the field is continuous at the outlet plane (and zero
        # behind it).
        ramp = ops.fmin(1.0, ahead / 0.05)
        return ramp * centre * lateral * vertical

    def local_coordinates(self, p_ned_m):
        """(along the jet, across it horizontally, up from the fan's centre), metres."""
        dx, dy = self.direction_ned
        rel_x = p_ned_m[0] - self.position_ned_m[0]
        rel_y = p_ned_m[1] - self.position_ned_m[1]
        up = -(p_ned_m[2] - self.position_ned_m[2])
        return rel_x * dx + rel_y * dy, -rel_x * dy + rel_y * dx, up

    def mean_wind_at(self, p_ned_m: np.ndarray) -> np.ndarray:
        return self._mean_and_along(p_ned_m)[0]

    def _mean_and_along(self, p_ned_m: np.ndarray) -> tuple[np.ndarray, float]:
        """The mean wind and the distance along the jet (the plant asks both each substep)."""
        along, across, up = self.local_coordinates([float(c) for c in p_ned_m[:3]])
        speed = self._scale * self._mean_speed(along, across, up)
        dx, dy = self.direction_ned
        return np.array([speed * dx, speed * dy, 0.0]), along

    def mean_wind_expression(self, p_ned_m, ops):
        """The mean wind (vx, vy, vz) at a symbolic position, e.g. ``ops = casadi`` and a
        casadi.SX 3-vector: the same formula as `mean_wind_at`, for optimisers."""
        along, across, up = self.local_coordinates(p_ned_m)
        speed = self._scale * self._mean_speed(along, across, up, ops)
        dx, dy = self.direction_ned
        return speed * dx, speed * dy, 0.0 * speed

    def turbulence_intensity(self, along_m: float) -> float:
        growth = 1.0 - math.exp(-max(along_m, 0.0) / self.intensity_length_m)
        return self.intensity_near + (self.intensity_far - self.intensity_near) * growth

    def wind_at(self, p_ned_m: np.ndarray, t_s: float) -> np.ndarray:
        mean, along = self._mean_and_along(p_ned_m)
        speed = math.hypot(mean[0], mean[1])
        if speed == 0.0:
            return mean
        sigma = self.turbulence_intensity(along) * speed
        position = np.asarray(p_ned_m, dtype=float)
        arguments = self._freqs * t_s - self._waves @ position + self._phases
        gusts = np.cos(arguments) @ self._amps
        return mean + sigma * gusts


SCENARIOS = {
    "calm": "no wind",
    "headwind-0.5": "the headwind fan, 0.5 m/s nominal",
    "headwind-1.0": "the headwind fan, 1.0 m/s nominal",
    "crosswind-0.5": "the crosswind fan, 0.5 m/s nominal",
    "crosswind-1.0": "the crosswind fan, 1.0 m/s nominal",
    "uniform:vx,vy,vz": "uniform wind, NED m/s, e.g. uniform:-0.5,0,0",
}


@dataclass(frozen=True)
class FanSite:
    """Where a fan stands and where it blows (NED, metres)."""

    position_ned_m: tuple[float, float, float]
    direction_ned: tuple[float, float]

    def jet(self, nominal_speed_mps: float, seed: int = 0) -> FanJet:
        return FanJet(nominal_speed_mps, self.position_ned_m, self.direction_ned, seed=seed)


@dataclass(frozen=True)
class FanSites:
    """The fans of the named scenarios, as the arena places them."""

    headwind: FanSite
    crosswind: FanSite


def parse_wind_scenario(name: str, sites: FanSites, seed: int = 0) -> WindField:
    """The wind field a scenario name stands for, with the arena's fans; WindScenarioError lists
    the valid names."""
    text = name.strip()
    if text == "calm":
        return UniformWind()
    for prefix, site in (("headwind-", sites.headwind), ("crosswind-", sites.crosswind)):
        if text in (f"{prefix}0.5", f"{prefix}1.0"):
            return site.jet(float(text[len(prefix) :]), seed)
    if text.startswith("uniform:"):
        parts = text[len("uniform:") :].split(",")
        try:
            values = tuple(float(p) for p in parts)
        except ValueError:
            values = ()
        if len(values) != 3 or not all(math.isfinite(v) for v in values):
            raise WindScenarioError(
                f"wind scenario {name!r}: expected uniform:vx,vy,vz with three finite numbers "
                "in m/s (NED), e.g. uniform:-0.5,0,0"
            )
        return UniformWind(values)
    known = ", ".join(SCENARIOS)
    raise WindScenarioError(f"unknown wind scenario {name!r} (known: {known})")


@dataclass(frozen=True)
class WindSum:
    """Several fields blowing at once (a wind file's uniform winds, fans and gusts): the sum."""

    parts: tuple[WindField, ...]

    def wind_at(self, p_ned_m: np.ndarray, t_s: float) -> np.ndarray:
        total = np.zeros(3)
        for part in self.parts:
            total = total + part.wind_at(p_ned_m, t_s)
        return total


def _smooth_window(value: float, start: float, end: float, ramp: float) -> float:
    """1 inside [start, end], 0 outside, with raised-cosine edges `ramp` wide (0: sharp)."""
    if ramp <= 0.0:
        return 1.0 if start <= value <= end else 0.0
    if value <= start - ramp or value >= end + ramp:
        return 0.0
    if start <= value <= end:
        return 1.0
    edge = start - value if value < start else value - end
    return 0.5 * (1.0 + math.cos(math.pi * edge / ramp))


@dataclass(frozen=True)
class Gust:
    """A uniform gust over a window of time (from the release) or of x (along the arena), or both:
    `velocity_ned_mps` inside, zero outside, with smooth edges `ramp_s` / `ramp_m` wide."""

    velocity_ned_mps: tuple[float, float, float]
    time_window_s: tuple[float, float] | None = None
    x_window_m: tuple[float, float] | None = None
    ramp_s: float = 0.0
    ramp_m: float = 0.0

    def __post_init__(self) -> None:
        UniformWind(self.velocity_ned_mps)  # the same check of the components
        for label, window in (("time", self.time_window_s), ("x", self.x_window_m)):
            if window is not None and not (
                all(math.isfinite(v) for v in window) and window[0] < window[1]
            ):
                raise WindScenarioError(f"gust {label} window must be [start, end], start < end")
        if self.ramp_s < 0 or self.ramp_m < 0:
            raise WindScenarioError("gust ramps must be ≥ 0")

    def wind_at(self, p_ned_m: np.ndarray, t_s: float) -> np.ndarray:
        weight = 1.0
        if self.time_window_s is not None:
            weight *= _smooth_window(t_s, *self.time_window_s, self.ramp_s)
        if self.x_window_m is not None:
            weight *= _smooth_window(float(p_ned_m[0]), *self.x_window_m, self.ramp_m)
        return weight * np.array(self.velocity_ned_mps, dtype=float)
