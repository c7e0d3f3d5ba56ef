"""Random search over the MPC's settings: what a wind scenario lets it trade, flown in lockstep.

Why: a target such as "heading within 5° and final |y| under 0.35 m in the 1.0 m/s crosswind" is
two objectives. Tuning one weight at a time hides the trade between them; flying many
configurations and keeping the non-dominated ones (the Pareto front of final |y| against max
|ψ|) shows it, and says whether any configuration meets both. `rgblimp bound` answers the same
question for any controller at all; this answers it for the MHE-MPC (fast back end) with the
knobs `station.problems.ocp.MpcSettings` offers.

Each configuration overrides these MpcSettings fields (the rest stay the paper's): the Qx weights
on y, z, φ, θ, ψ, v_y and the rates; Qu; the soft mass-rate weight; the terminal cost kind and
scale; the delay compensation. Ranges in `sample_overrides`. Configuration 0 is the paper's
(no overrides), the baseline of every search. A configuration is judged by its worst flight over
the given turbulence seeds. Flights are deterministic for a seed, so a search is reproducible.
"""

from __future__ import annotations

import dataclasses
import math
import random
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from firmware_protocol.state import DOWN
from station.experiments.executors import Executor, run_all
from station.flight.catalogue import make_controller, make_estimator
from station.params.vehicle import load_vehicle
from station.problems.ocp import MpcSettings
from station.simulation.lockstep import FlightSettings, run_flight


@dataclasses.dataclass(frozen=True)
class Outcome:
    """One configuration's worst flight over the seeds (or why it could not fly)."""

    index: int
    overrides: dict[str, Any]
    final_abs_y_m: float
    max_abs_psi_deg: float
    min_altitude_m: float
    max_altitude_m: float
    exit_reasons: tuple[str, ...]
    error: str | None = None

    def meets(self, y_limit_m: float, psi_limit_deg: float) -> bool:
        return (
            self.error is None
            and self.final_abs_y_m < y_limit_m
            and self.max_abs_psi_deg < psi_limit_deg
            and all(reason == "arena-end" for reason in self.exit_reasons)
        )

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self) | {"exit_reasons": list(self.exit_reasons)}


def sample_overrides(rng: random.Random) -> dict[str, Any]:
    """One random configuration (log-uniform weights; some weights left at the paper's 0)."""

    def log_uniform(low: float, high: float) -> float:
        return round(math.exp(rng.uniform(math.log(low), math.log(high))), 3)

    weights = list(MpcSettings().state_weights)
    weights[1], weights[2] = log_uniform(3, 100), log_uniform(3, 100)  # y, z
    weights[3] = rng.choice([0.0, log_uniform(1, 200)])  # φ
    weights[4] = rng.choice([0.0, log_uniform(1, 100)])  # θ
    weights[5] = log_uniform(30, 1000)  # ψ
    weights[7] = rng.choice([0.0, log_uniform(1, 100)])  # v_y
    weights[9], weights[10], weights[11] = (
        log_uniform(1, 100),
        log_uniform(1, 50),
        log_uniform(1, 100),
    )  # p, q, r
    return {
        "state_weights": tuple(weights),
        "input_rate_weights": (
            log_uniform(50, 2000),
            log_uniform(50, 3000),
            log_uniform(50, 3000),
        ),
        "mass_rate_weight": rng.choice([0.0, log_uniform(1e3, 1e5)]),
        "terminal_cost": rng.choice(["stage", "lqr"]),
        "terminal_scale": log_uniform(0.05, 3.0),
        "input_delay_s": rng.choice([0.0, 0.05, 0.1]),
    }


def configurations(count: int, seed: int) -> list[dict[str, Any]]:
    """The paper's configuration ({}) followed by `count − 1` random ones."""
    rng = random.Random(seed)
    return [{}] + [sample_overrides(rng) for _ in range(count - 1)]


def evaluate(
    index: int, overrides: dict[str, Any], vehicle: str, wind: str, seeds: Sequence[int]
) -> Outcome:
    """Fly the MHE-MPC (fast back end) with `overrides` once per seed; the worst of each figure."""
    params = load_vehicle(vehicle)
    ys, psis, lows, highs, reasons = [], [], [], [], []
    try:
        settings = MpcSettings(**overrides)
        for seed in seeds:
            estimator = make_estimator("mhe-fast", params)
            controller = make_controller("mpc-fast", params, settings)
            estimator.setup()
            controller.setup()
            result = run_flight(params, estimator, controller, FlightSettings(wind=wind, seed=seed))
            altitude = -result.x_true[result.controlled, DOWN]
            ys.append(abs(result.metrics.final_y_m))
            psis.append(result.metrics.max_abs_psi_deg)
            lows.append(float(np.min(altitude)))
            highs.append(float(np.max(altitude)))
            reasons.append(result.exit_reason)
    except Exception as exc:  # a configuration that cannot be built or flown is a result too
        return Outcome(index, overrides, math.nan, math.nan, math.nan, math.nan, (), repr(exc))
    return Outcome(index, overrides, max(ys), max(psis), min(lows), max(highs), tuple(reasons))


def pareto_front(outcomes: Iterable[Outcome]) -> list[Outcome]:
    """The flown configurations no other beats on both final |y| and max |ψ|, by final |y|."""
    flown = [o for o in outcomes if o.error is None]
    front = [
        o
        for o in flown
        if not any(
            p.final_abs_y_m <= o.final_abs_y_m
            and p.max_abs_psi_deg <= o.max_abs_psi_deg
            and (p.final_abs_y_m, p.max_abs_psi_deg) != (o.final_abs_y_m, o.max_abs_psi_deg)
            for p in flown
        )
    ]
    return sorted(front, key=lambda o: (o.final_abs_y_m, o.max_abs_psi_deg))


def _evaluate(args: tuple[int, dict[str, Any], str, str, tuple[int, ...]]) -> Outcome:
    return evaluate(*args)


def search(
    count: int,
    seed: int,
    vehicle: str,
    wind: str,
    seeds: Sequence[int],
    executor: Executor | int = 1,
    progress: bool | None = None,
) -> list[Outcome]:
    """Every configuration's outcome, in configuration order, flown where `executor` says
    (station/experiments/executors.py; an int: that many local processes)."""
    configs = configurations(count, seed)
    items = [(i, c, vehicle, wind, tuple(seeds)) for i, c in enumerate(configs)]
    where = executor if isinstance(executor, Executor) else Executor(jobs=executor)
    return run_all(_evaluate, items, where, progress=progress, label="configurations")
