"""The paper's experiment as a campaign: every controller in every wind, many seeded trials, the
paper's figures of merit per condition, and its qualitative claims checked.

A trial is the flight core's flight in lockstep (station/simulation/lockstep.py: the plant with
actuator dynamics, the turbulent fan jets, mocap noise and latency), exactly what the station
flies. Trial-to-trial variation comes from one seed per (wind, trial): the jet's turbulence, the
mocap noise, and where the releaser holds the vehicle (`Variation`: a few cm aside and down, a
degree or so of heading). The seed does not depend on the controller, so the controllers of a
condition meet the same gusts from the same start (a paired comparison), and it does not depend
on which process flies the trial: the results are a pure function of (`seed`, wind, trial).

`fly_trial` flies one `TrialSpec` in whichever process runs it (station/experiments/executors.py:
this process, local worker processes, or a Dask cluster); each process builds a controller's
solvers once and reuses them (the flight core resets them at every release).

`campaign_rows` aggregates trials into one row per (controller, wind); see `row` for its keys. The
cRMSE window of a wind is the shortest flight among that wind's trials (every controller) that
stayed in the corridor, so every row of a wind is summed over the same seconds; a trial that left
the corridor before the window ends has no cRMSE and counts in `corridor_exits` (a failure,
never a good score).
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from station.common.lifecycle import WindField
from station.estimation.wind_map import WindMap
from station.experiments.series import FlightSeries, series_of_flight, trial_metrics
from station.experiments.series import wind_probe_x_m as probe_x
from station.flight import catalogue
from station.params.arena import Arena, paper_arena
from station.params.mismatch import Mismatch
from station.params.vehicle import VehicleParams, load_vehicle
from station.simulation.lockstep import FlightResult, FlightSettings, run_flight
from station.simulation.winds import scenario_label

CONTROLLERS = ("open-loop", "pid", "mhe-mpc")
WINDS = ("calm", "headwind-0.5", "headwind-1.0", "crosswind-0.5", "crosswind-1.0")
TRIALS = 12
"""The paper's protocol at full size: 3 controllers × 5 winds × 12 trials = 180 flights."""

PAPER = {
    # MODEL.md "Reported results" (paper §V): the final lateral offsets (the paper gives one figure
    # per wind direction without its speed; shown beside the 1.0 m/s conditions) and the MHE's
    # mean wind estimate at the probe point.
    ("mhe-mpc", "headwind-1.0"): {"final_y_m": 0.05, "wind_est_mps": 1.1},
    ("mhe-mpc", "crosswind-1.0"): {"final_y_m": 0.31, "wind_est_mps": 0.9},
    ("mhe-mpc", "headwind-0.5"): {"wind_est_mps": 0.3},
    ("mhe-mpc", "crosswind-0.5"): {"wind_est_mps": 0.5},
    ("pid", "headwind-1.0"): {"final_y_m": 0.85},
    ("pid", "crosswind-1.0"): {"final_y_m": -1.13},
}


@dataclass(frozen=True)
class Variation:
    """How much trials differ beyond the seed's turbulence and mocap noise (standard deviations
    of the releaser's hold; E: a releaser re-loaded by hand, not a measured figure)."""

    release_east_m: float = 0.02
    release_altitude_m: float = 0.02
    release_yaw_deg: float = 1.0


@dataclass(frozen=True)
class TrialSpec:
    controller: str
    wind: str
    """A scenario name or a wind file's path (station/simulation/winds.py)."""
    trial: int
    seed: int
    vehicle: str = "rgblimp-q"
    mismatch: Mismatch | None = None
    arena: Arena = field(default_factory=paper_arena)
    variation: Variation = field(default_factory=Variation)
    time_limit_s: float = 20.0


def trial_seed(campaign_seed: int, wind: str, trial: int) -> int:
    """The seed of trial `trial` in `wind`: the same for every controller and every executor."""
    text = f"{campaign_seed}/{scenario_label(wind)}/{trial}".encode()
    return int.from_bytes(hashlib.sha256(text).digest()[:4], "little") & 0x7FFFFFFF


def plan(
    controllers: Sequence[str],
    winds: Sequence[str],
    trials: int,
    seed: int = 0,
    **common: Any,
) -> list[TrialSpec]:
    """Every trial of a campaign, condition by condition."""
    return [
        TrialSpec(c, w, k, trial_seed(seed, w, k), **common)
        for w in winds
        for c in controllers
        for k in range(trials)
    ]


def settings_of(spec: TrialSpec, params: VehicleParams) -> FlightSettings:
    """The lockstep flight a spec stands for (its release jitter drawn from its seed)."""
    rng = np.random.default_rng([spec.seed, 1])
    v = spec.variation
    east, down, yaw = rng.normal(0.0, 1.0, 3) * (
        v.release_east_m, v.release_altitude_m, math.radians(v.release_yaw_deg),
    )  # fmt: skip
    return FlightSettings.in_arena(
        spec.arena, wind=spec.wind, seed=spec.seed, time_limit_s=spec.time_limit_s,
        start_altitude_m=spec.arena.release.altitude_m - float(down),
        release_east_m=float(east),
        release_yaw_rad=math.radians(spec.arena.release.heading_deg) + float(yaw),
        plant_params=None if spec.mismatch is None else spec.mismatch.apply(params),
    )  # fmt: skip


_PAIRS: dict[tuple[str, str], tuple[Any, Any]] = {}
_VEHICLES: dict[str, VehicleParams] = {}
builds = 0
"""How many controller pairs this process has built (for the tests: once per controller)."""


def _vehicle(name: str) -> VehicleParams:
    if name not in _VEHICLES:
        _VEHICLES[name] = load_vehicle(name)
    return _VEHICLES[name]


def _pair(controller: str, vehicle: str) -> tuple[Any, Any]:
    global builds
    key = (catalogue.canonical(controller), vehicle)
    if key not in _PAIRS:
        estimator, ctrl = catalogue.make_pair(controller, _vehicle(vehicle))
        estimator.setup()
        ctrl.setup()
        _PAIRS[key] = (estimator, ctrl)
        builds += 1
    return _PAIRS[key]


@dataclass
class TrialOutcome:
    spec: TrialSpec
    series: FlightSeries
    exit_reason: str
    estimator_failures: int
    controller_failures: int


def fly_spec(spec: TrialSpec, wind_map: WindField | None = None) -> FlightResult:
    """The lockstep flight of one trial in this process (solvers built on first use here, then
    reused), with `wind_map` for a controller that predicts with one (catalogue.MAP_PAIRS:
    `mhe-mpc-map`, then as `mhe-mpc-track` without one); the others fly the same flight with or
    without it."""
    params = _vehicle(spec.vehicle)
    estimator, controller = _pair(spec.controller, spec.vehicle)
    if catalogue.canonical(spec.controller) in catalogue.MAP_PAIRS:
        # The pair is reused trial after trial: each is given its own map (or none).
        controller.wind_map = wind_map
    return run_flight(params, estimator, controller, settings_of(spec, params))


def fly_trial(spec: TrialSpec, wind_map: WindMap | None = None) -> TrialOutcome:
    """One trial flown (`fly_spec`) as the campaign judges it."""
    result = fly_spec(spec, wind_map)
    counters = result.counters
    return TrialOutcome(
        spec,
        series_of_flight(result),
        result.exit_reason,
        int(counters.get("estimator failures", 0)),
        int(counters.get("controller failures", 0)),
    )


def uses_mhe(controller: str) -> bool:
    return catalogue.canonical(controller).startswith("mhe")


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def _std(values: list[float]) -> float | None:
    return float(np.std(values, ddof=1)) if len(values) > 1 else (0.0 if values else None)


def crmse_window_s(outcomes: Sequence[TrialOutcome], lateral_limit_m: float) -> float:
    """The shortest flight among those that stayed in the corridor (all, if none did)."""
    stayed = [
        o.series.duration_s
        for o in outcomes
        if not np.any(np.abs(o.series.y_m) >= lateral_limit_m - 1e-9)
    ]
    durations = stayed or [o.series.duration_s for o in outcomes]
    return min(durations) if durations else 0.0


def campaign_rows(outcomes: Sequence[TrialOutcome]) -> list[dict[str, Any]]:
    """One row per (controller, wind), in the order the trials were planned."""
    by_wind: dict[str, list[TrialOutcome]] = {}
    for o in outcomes:
        by_wind.setdefault(o.spec.wind, []).append(o)
    rows = []
    for wind, group in by_wind.items():
        limit = group[0].spec.arena.limits.lateral_limit_m
        window = crmse_window_s(group, limit)
        cells: dict[str, list[TrialOutcome]] = {}
        for o in group:
            cells.setdefault(o.spec.controller, []).append(o)
        for controller, trials in cells.items():
            rows.append(row(controller, wind, sorted(trials, key=lambda o: o.spec.trial), window))
    return rows


def row(
    controller: str, wind: str, trials: Sequence[TrialOutcome], window_s: float
) -> dict[str, Any]:
    """{"controller", "wind", "trials", "final_y_m" (per trial), "final_y_mean_m",
    "final_y_std_m", "rmse_y_m", "rmse_psi_deg", "crmse_y_m", "crmse_psi_deg" (means over the
    trials that flew the window; None if none did), "corridor_exits", "wind_est_err_mps" (the
    MHE's; None for controllers without one), and more: "wind_label", "seeds", "rmse_y_std_m",
    "rmse_psi_std_m", "crmse_y_std_m", "crmse_psi_std_deg", "crmse_window_s", "crmse_trials",
    "exit_x_m" (where each exit happened), "exit_reasons", "max_abs_psi_deg" (worst trial),
    "wind_probe_x_m", "wind_est_ned_mps" and "wind_true_ned_mps" (means), "probe_altitude_m"
    (the mean altitude there), "estimator_failures",
    "controller_failures", "paper" (the paper's figures for this cell, if any)}."""
    limit = trials[0].spec.arena.limits.lateral_limit_m
    x0 = probe_x(scenario_label(wind))
    metrics = [
        trial_metrics(o.series, window_s=window_s, lateral_limit_m=limit, probe_x_m=x0)
        for o in trials
    ]
    final_y = [m.final_y_m for m in metrics]
    crmse_y = [m.crmse_y_m for m in metrics if m.crmse_y_m is not None]
    crmse_psi = [m.crmse_psi_deg for m in metrics if m.crmse_psi_deg is not None]
    mhe = uses_mhe(controller)
    errs = [m.wind_est_err_mps for m in metrics if m.wind_est_err_mps is not None] if mhe else []
    est = [m.wind_est_ned_mps for m in metrics if m.wind_est_ned_mps is not None] if mhe else []
    true = [m.wind_true_ned_mps for m in metrics if m.wind_true_ned_mps is not None]
    label = scenario_label(wind)
    return {
        "controller": controller,
        "wind": label,
        "trials": len(trials),
        "final_y_m": final_y,
        "final_y_mean_m": _mean(final_y),
        "final_y_std_m": _std(final_y),
        "rmse_y_m": _mean([m.rmse_y_m for m in metrics]),
        "rmse_psi_deg": _mean([m.rmse_psi_deg for m in metrics]),
        "crmse_y_m": _mean(crmse_y),
        "crmse_psi_deg": _mean(crmse_psi),
        "corridor_exits": sum(m.corridor_exit for m in metrics),
        "wind_est_err_mps": _mean(errs),
        "wind_scenario": wind,
        "seeds": [o.spec.seed for o in trials],
        "rmse_y_std_m": _std([m.rmse_y_m for m in metrics]),
        "rmse_psi_std_deg": _std([m.rmse_psi_deg for m in metrics]),
        "crmse_y_std_m": _std(crmse_y),
        "crmse_psi_std_deg": _std(crmse_psi),
        "crmse_window_s": window_s,
        "crmse_trials": len(crmse_y),
        "exit_x_m": [m.exit_x_m for m in metrics if m.exit_x_m is not None],
        "exit_reasons": [o.exit_reason for o in trials],
        "max_abs_psi_deg": max((m.max_abs_psi_deg for m in metrics), default=math.nan),
        "wind_probe_x_m": x0,
        "probe_altitude_m": _mean([m.probe_altitude_m for m in metrics if m.probe_altitude_m]),
        "wind_est_ned_mps": np.mean(est, axis=0).tolist() if est else None,
        "wind_true_ned_mps": np.mean(true, axis=0).tolist() if true else None,
        "estimator_failures": sum(o.estimator_failures for o in trials),
        "controller_failures": sum(o.controller_failures for o in trials),
        "paper": PAPER.get((catalogue.canonical(controller).replace("-fast", ""), label), {}),
    }


def claims(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The paper's qualitative claims (MODEL.md "Reported results") against the rows: each
    {"claim", "wind", "holds" (True/False, None when the rows cannot tell), "figures"}."""
    cells = {(catalogue.canonical(r["controller"]), r["wind"]): r for r in rows}
    mpc = catalogue.canonical("mhe-mpc")
    out: list[dict[str, Any]] = []
    for wind in ("headwind-1.0", "crosswind-1.0"):
        a, b = cells.get((mpc, wind)), cells.get(("pid", wind))
        holds = None
        figures: dict[str, Any] = {}
        if a and b and a["crmse_y_m"] is not None and b["crmse_y_m"] is not None:
            ratio = a["crmse_y_m"] / b["crmse_y_m"] if b["crmse_y_m"] > 0 else math.inf
            holds = bool(ratio <= 0.5)
            figures = {"mhe_mpc_crmse_y_m": a["crmse_y_m"], "pid_crmse_y_m": b["crmse_y_m"],
                       "ratio": ratio}  # fmt: skip
        out.append({"claim": "MHE-MPC's cRMSE of y at most half of PID's", "wind": wind,
                    "holds": holds, "figures": figures})  # fmt: skip
        ol = cells.get(("open-loop", wind))
        out.append({
            "claim": "open loop leaves the corridor", "wind": wind,
            "holds": None if ol is None else bool(ol["corridor_exits"] == ol["trials"]),
            "figures": {} if ol is None else {
                "corridor_exits": ol["corridor_exits"], "trials": ol["trials"],
                "final_y_mean_m": ol["final_y_mean_m"],
            },
        })  # fmt: skip
    for wind in ("crosswind-0.5", "crosswind-1.0", "headwind-0.5", "headwind-1.0"):
        a = cells.get((mpc, wind))
        if a is None or a["wind_est_err_mps"] is None:
            continue
        out.append({
            "claim": "the MHE's wind estimate within 0.15 m/s of the true wind in the jet",
            "wind": wind, "holds": bool(a["wind_est_err_mps"] <= 0.15),
            "figures": {"wind_est_err_mps": a["wind_est_err_mps"],
                        "wind_probe_x_m": a["wind_probe_x_m"],
                        "wind_est_ned_mps": a["wind_est_ned_mps"],
                        "wind_true_ned_mps": a["wind_true_ned_mps"]},
        })  # fmt: skip
    return out
