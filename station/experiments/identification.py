"""Identification of a vehicle's uncertain parameters from recorded flights.

What is fitted (`PARAMETERS`, by default `DEFAULT_PARAMETERS`): the aerodynamic coefficients
that decide steady flight and its asymmetries (the yaw-moment offset C_Tz0, the roll-moment and
side-force offsets, C_D0, C_L0, C_Ty0, the yaw stiffness C_Tzβ and the yaw damping K_z). Masses,
inertia and geometry stay as the vehicle file has them (they come from weighing and CAD, and
trade against the coefficients one for one, so the data cannot tell them apart).

How: each flight is simulated with the plant (sim_device, the physics both the plant and the
station's model implement) from its first recorded state with its recorded inputs, exactly as
`rgblimp validate-model` replays it (station.experiments.validation). The residuals are the
differences, simulated minus recorded, of four slowly varying quantities averaged over 0.25 s
bins along the whole flight: speed |v_b|, pitch θ, roll φ and turn rate ψ̇, each divided by a
scale of the size of the validation tolerances (`SERIES_SCALES`) and by √bins, so that a 60 s
spiral weighs as much as a 6 s straight flight. Position and heading are left out: they
integrate the errors and would make a long flight's residual grow without bound. A weak prior,
`prior_weight`·(θ − θ_nominal)/σ, keeps directions the flights cannot see at the nominal values.

The optimiser is SciPy's `least_squares` (trust-region reflective, bounds on the physically
signed parameters, a forward-difference Jacobian). Why this and not CasADi/IPOPT on a multiple-
shooting NLP: the residual is a plain simulation that the plant already does, with 8 unknowns
and a few hundred residuals; `least_squares` is the standard tool for such a small
nonlinear least-squares problem, needs no second implementation of the flights in CasADi, and
gives the Jacobian at the solution for the parameters' standard errors. Multiple shooting pays
off for long horizons with unstable dynamics; the blimp's flights are stable and the
single-shooting fit converges in a few iterations (docs/experiments.md, Identify a lab's
vehicle).

Validation: the flights are split (`split_flights`) into a training and a held-out half, the fit
sees only the training half, and both the nominal and the identified vehicle are then judged
on every flight with the validation's steady-state metrics (speed, pitch, turn rate over the last
half of the flight).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from station.common.errors import UserError
from station.common.flight_csv import SAMPLE_RATE_HZ, Flight
from station.experiments.validation import compare, simulate, steady_state
from station.params.vehicle import VehicleParams


@dataclass(frozen=True)
class Parameter:
    """One fitted number: `table.field[index]` of the vehicle file."""

    table: str
    field: str
    index: int | None
    label: str
    sigma: float
    """Prior standard deviation and the optimiser's scale (the parameter is fitted as
    z = (θ − θ_nominal)/σ)."""
    lower: float = -math.inf
    upper: float = math.inf

    @property
    def key(self) -> str:
        suffix = "" if self.index is None else f"[{self.index}]"
        return f"{self.table}.{self.field}{suffix}"


PARAMETERS = {
    "yaw_offset": Parameter("aero", "yaw_moment_m", 0, "C_Tz0, yaw-moment offset (m)", 0.005),
    "roll_offset": Parameter("aero", "roll_moment_m", 0, "C_Tx0, roll-moment offset (m)", 0.01),
    "side_offset": Parameter("aero", "side", 0, "C_S0, side-force offset", 0.02),
    "drag": Parameter("aero", "drag", 0, "C_D0, zero-lift drag", 0.05, lower=0.01),
    "drag_alpha": Parameter("aero", "drag", 1, "C_Dα, drag growth with α² (1/rad²)", 1.0),
    "lift": Parameter("aero", "lift", 0, "C_L0, lift at zero α", 0.05),
    "lift_alpha": Parameter("aero", "lift", 1, "C_Lα, lift slope (1/rad)", 0.5),
    "pitch_moment": Parameter("aero", "pitch_moment_m", 0, "C_Ty0, pitch-moment offset (m)", 0.01),
    "yaw_stiffness": Parameter("aero", "yaw_moment_m", 2, "C_Tzβ, yaw stiffness (m/rad)", 0.05),
    "yaw_damping": Parameter(
        "aero", "rate_damping_nms", 2, "K_z, yaw-rate damping (N·m·s/rad)", 0.005, upper=-1e-4
    ),
}
DEFAULT_PARAMETERS = (
    "yaw_offset",
    "roll_offset",
    "side_offset",
    "drag",
    "lift",
    "pitch_moment",
    "yaw_stiffness",
    "yaw_damping",
)

SERIES_BIN_S = 0.25
SERIES_NAMES = ("speed_mps", "pitch_rad", "roll_rad", "turn_rate_radps")
SERIES_SCALES = np.array([0.05, math.radians(2.0), math.radians(2.0), math.radians(2.0)])
"""Residual scales: 0.05 m/s, 2°, 2°, 2°/s (the validation's pitch and turn-rate tolerances;
a third of its speed tolerance, so that the offsets do not buy turn rate with speed)."""
PRIOR_WEIGHT = 0.1
DIVERGED_RESIDUAL = 100.0
"""Each residual of a flight whose simulation diverged (the optimiser steps back from it)."""
STRAIGHT_TURN_DPS = 15.0
"""A flight whose recorded steady turn is slower than this is a straight flight."""


def parameter_value(params: VehicleParams, p: Parameter) -> float:
    value = getattr(getattr(params, p.table), p.field)
    return float(value if p.index is None else value[p.index])


def with_values(params: VehicleParams, values: dict[str, float]) -> VehicleParams:
    """`params` with the named `PARAMETERS` set to `values`."""
    for name, v in values.items():
        p = PARAMETERS[name]
        section = getattr(params, p.table)
        if p.index is None:
            new: Any = float(v)
        else:
            items = list(getattr(section, p.field))
            items[p.index] = float(v)
            new = tuple(items)
        params = dataclasses.replace(
            params, **{p.table: dataclasses.replace(section, **{p.field: new})}
        )
    return params


def series(states: np.ndarray, sample_rate_hz: float = SAMPLE_RATE_HZ) -> np.ndarray:
    """(bins, 4) bin means of speed, θ, φ and ψ̇ (from the Euler-rate relation) of a trajectory."""
    phi, theta = states[:, 3], states[:, 4]
    q, r = states[:, 10], states[:, 11]
    psi_dot = (q * np.sin(phi) + r * np.cos(phi)) / np.cos(theta)
    values = np.column_stack([np.linalg.norm(states[:, 6:9], axis=1), theta, phi, psi_dot])
    per_bin = max(1, round(SERIES_BIN_S * sample_rate_hz))
    bins = len(values) // per_bin
    return values[: bins * per_bin].reshape(bins, per_bin, 4).mean(axis=1)


def flight_residuals(params: VehicleParams, flight: Flight, recorded: np.ndarray) -> np.ndarray:
    """The scaled residuals of one flight (`recorded` = `series(flight.states)`)."""
    try:
        sim = series(simulate(params, flight))
    except UserError:
        return np.full(recorded.size, DIVERGED_RESIDUAL)
    if not np.all(np.isfinite(sim)):
        return np.full(recorded.size, DIVERGED_RESIDUAL)
    return (((sim - recorded) / SERIES_SCALES) / math.sqrt(len(recorded))).ravel()


@dataclass(frozen=True)
class FitResult:
    values: dict[str, float]
    nominal: dict[str, float]
    sigma: dict[str, float]
    """Standard errors from the Jacobian at the solution (Gauss-Newton covariance)."""
    cost_nominal: float
    cost: float
    evaluations: int
    status: str
    seconds: float


def fit(
    params: VehicleParams,
    flights: Sequence[Flight],
    names: Sequence[str] = DEFAULT_PARAMETERS,
    max_evaluations: int = 20,
    prior_weight: float = PRIOR_WEIGHT,
) -> FitResult:
    """Least-squares fit of the named parameters to the flights (see the module docstring)."""
    from scipy.optimize import least_squares

    if not flights:
        raise UserError("no flights to fit the parameters to")
    unknown = [n for n in names if n not in PARAMETERS]
    if unknown:
        raise UserError(f"unknown parameter {unknown[0]!r} (known: {', '.join(PARAMETERS)})")
    spec = [PARAMETERS[n] for n in names]
    theta0 = np.array([parameter_value(params, p) for p in spec])
    sig = np.array([p.sigma for p in spec])
    recorded = [series(f.states) for f in flights]

    def params_of(z: np.ndarray) -> VehicleParams:
        return with_values(params, dict(zip(names, theta0 + sig * z, strict=True)))

    def residuals(z: np.ndarray) -> np.ndarray:
        trial = params_of(z)
        parts = [flight_residuals(trial, f, r) for f, r in zip(flights, recorded, strict=True)]
        return np.concatenate([*parts, prior_weight * z])

    lower = np.array([(p.lower - t) / s for p, t, s in zip(spec, theta0, sig, strict=True)])
    upper = np.array([(p.upper - t) / s for p, t, s in zip(spec, theta0, sig, strict=True)])
    z0 = np.clip(np.zeros(len(spec)), lower + 1e-9, upper - 1e-9)
    start = time.perf_counter()
    r0 = residuals(z0)
    result = least_squares(
        residuals,
        z0,
        bounds=(lower, upper),
        method="trf",
        diff_step=1e-3,
        max_nfev=max_evaluations,
        x_scale=1.0,
    )
    theta = theta0 + sig * result.x
    jac = result.jac[: -len(spec)]  # the flights' part: the prior is not data
    dof = max(1, len(result.fun) - len(spec))
    s2 = 2.0 * result.cost / dof
    try:
        cov = np.linalg.inv(jac.T @ jac) * s2
        std = sig * np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        std = np.full(len(spec), math.inf)
    return FitResult(
        values={n: float(v) for n, v in zip(names, theta, strict=True)},
        nominal={n: float(v) for n, v in zip(names, theta0, strict=True)},
        sigma={n: float(v) for n, v in zip(names, std, strict=True)},
        cost_nominal=float(0.5 * r0 @ r0),
        cost=float(result.cost),
        evaluations=int(result.nfev),
        status=str(result.message),
        seconds=time.perf_counter() - start,
    )


# -- the split and the judgement --------------------------------------------------------------
def input_group(flight: Flight) -> tuple[float, ...] | None:
    """The flight's inputs when they are constant (flights with identical inputs form a group),
    else None."""
    u = flight.inputs
    if np.ptp(u, axis=0).max() > 1e-9:
        return None
    return tuple(round(float(v), 6) for v in u[0])


def split_flights(flights: Sequence[Flight], rule: str) -> tuple[list[Flight], list[Flight]]:
    """(train, held out). "alternate": within each group of flights with identical inputs, in
    file order, every second flight is held out; the flights in no group of two or more are
    pooled and alternated the same way. "none": every flight trains, none is held out."""
    if rule == "none":
        return list(flights), []
    if rule != "alternate":
        raise UserError(f"unknown split {rule!r} (known: alternate, none)")
    groups: dict[Any, list[Flight]] = {}
    for f in sorted(flights, key=lambda f: f.file):
        groups.setdefault(input_group(f), []).append(f)
    singles = [f for key, g in groups.items() for f in g if key is None or len(g) == 1]
    pools = [g for key, g in groups.items() if key is not None and len(g) > 1] + [singles]
    train: list[Flight] = []
    held: list[Flight] = []
    for pool in pools:
        for i, f in enumerate(pool):
            (held if i % 2 else train).append(f)
    if not train:
        raise UserError("no flight left to fit on (give at least two flights, or --split none)")
    return train, held


def judge_flight(nominal: VehicleParams, identified: VehicleParams, flight: Flight) -> dict:
    data = steady_state(flight.states)
    row: dict[str, Any] = {
        "file": flight.file,
        "kind": "straight" if abs(data["turn_rate_dps"]) < STRAIGHT_TURN_DPS else "spiral",
        "group": input_group(flight),
        "data": data,
    }
    for label, params in (("nominal", nominal), ("identified", identified)):
        sim = steady_state(simulate(params, flight))
        row[label] = {"sim": sim, **compare(data, sim)}
    return row


def _block(rows: list[dict], label: str) -> dict[str, Any]:
    straight = [r for r in rows if r["kind"] == "straight"]
    spiral = [r for r in rows if r["kind"] == "spiral"]

    def err(r: dict, key: str) -> float:
        return float(r[label]["errors"][key])

    out: dict[str, Any] = {
        "n": len(rows),
        "speed_within": sum(r[label]["within"]["speed"] for r in rows),
        "pitch_within": sum(r[label]["within"]["pitch"] for r in rows),
        "speed_max_abs_rel_error": max((abs(err(r, "speed_rel")) for r in rows), default=0.0),
        "pitch_max_abs_error_deg": max((abs(err(r, "pitch_deg")) for r in rows), default=0.0),
        "straight_n": len(straight),
        "spiral_n": len(spiral),
    }
    if straight:
        out["straight_turn_bias_dps"] = float(np.mean([err(r, "turn_rate_dps") for r in straight]))
        out["straight_mean_abs_turn_error_dps"] = float(
            np.mean([abs(err(r, "turn_rate_dps")) for r in straight])
        )
        out["straight_sim_turn_dps"] = float(
            np.mean([r[label]["sim"]["turn_rate_dps"] for r in straight])
        )
        out["straight_data_turn_dps"] = float(
            np.mean([r["data"]["turn_rate_dps"] for r in straight])
        )
    if spiral:
        out["spiral_mean_abs_turn_error_dps"] = float(
            np.mean([abs(err(r, "turn_rate_dps")) for r in spiral])
        )
        out["spiral_turn_within"] = sum(r[label]["within"]["turn_rate"] for r in spiral)
    return out


def summarise(rows: list[dict]) -> dict[str, Any]:
    subsets = {
        "all": rows,
        "train": [r for r in rows if r["set"] == "train"],
        "held_out": [r for r in rows if r["set"] == "held-out"],
    }
    return {
        name: {label: _block(sub, label) for label in ("nominal", "identified")}
        for name, sub in subsets.items()
        if sub
    }


def groups(rows: list[dict]) -> list[dict[str, Any]]:
    """Flights with identical inputs: their recorded turn rates, spread and the two models'."""
    by: dict[Any, list[dict]] = {}
    for r in rows:
        if r["group"] is not None:
            by.setdefault(r["group"], []).append(r)
    out = []
    for key, members in by.items():
        if len(members) < 2:
            continue
        turns = [r["data"]["turn_rate_dps"] for r in members]
        out.append(
            {
                "inputs": list(key),
                "files": [r["file"] for r in members],
                "data_turn_mean_dps": float(np.mean(turns)),
                "data_turn_spread_dps": float(np.ptp(turns)),
                "nominal_turn_mean_dps": float(
                    np.mean([r["nominal"]["sim"]["turn_rate_dps"] for r in members])
                ),
                "identified_turn_mean_dps": float(
                    np.mean([r["identified"]["sim"]["turn_rate_dps"] for r in members])
                ),
            }
        )
    return out


def targets(summary: dict[str, Any], bias_dps: float = 0.5) -> dict[str, Any]:
    """The issue's targets, measured: straight bias, speed and pitch bounds, spirals no worse."""
    out: dict[str, Any] = {}
    for name in ("all", "held_out"):
        if name not in summary:
            continue
        nom, ide = summary[name]["nominal"], summary[name]["identified"]
        checks: dict[str, Any] = {
            "speed_and_pitch_within_on_every_flight": ide["speed_within"] == ide["n"]
            and ide["pitch_within"] == ide["n"],
        }
        if "straight_turn_bias_dps" in ide:
            checks["straight_bias_within_dps"] = bias_dps
            checks["straight_bias_met"] = abs(ide["straight_turn_bias_dps"]) <= bias_dps
        if "spiral_mean_abs_turn_error_dps" in ide:
            checks["spirals_no_worse"] = (
                ide["spiral_mean_abs_turn_error_dps"] <= nom["spiral_mean_abs_turn_error_dps"]
                and ide["spiral_turn_within"] >= nom["spiral_turn_within"]
            )
        out[name] = checks
    return out
