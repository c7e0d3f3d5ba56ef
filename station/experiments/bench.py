"""Closed-loop solve-time benchmark of the MHE/MPC back ends: one lockstep flight each.

Each back end (station/flight/catalogue.py BACKENDS: the fast real-time iteration, the do-mpc
reference, or the PID baseline) is built and set up before any flies, so the flights run on the
same code and the compile/load time stays out of them; each then flies the same flight (plant,
wind, seed, mocap noise) through the flight core. Reported per back end: the solve times the
solvers give in their statistics (station/common/percentiles.py), the mean iterations and the
failures, for the MHE, the MPC and both together per tick, and the flight's closed-loop cost
and final |y|; with the fast back end among them, every back end's per-tick p50 and p99 over
the fast one's (`ratio_over_fast`: a shared machine slows them alike). Back end "map" flies
with the flight's true mean wind as its map (the ceiling a learned map can reach), sampled on
the grid of a learned map and queried as one (`OracleWindMap.gridded`).
`rgblimp bench` prints it (station/commands/bench.py documents the JSON).
"""

from __future__ import annotations

import time
from typing import Any

from station.common.lifecycle import SolveStats, WindField
from station.common.percentiles import summary
from station.experiments.oracle_map import OracleWindMap
from station.flight.catalogue import BACKENDS, make_pair
from station.params.vehicle import VehicleParams
from station.simulation.lockstep import FlightResult, FlightSettings, run_flight

REFERENCE = "dompc"
FAST = "fast"


def solve_stats(samples: list[SolveStats]) -> dict[str, float | int]:
    """Percentiles of the solve times (ms), mean iterations, failures and ticks."""
    s = summary(st.solve_time_ms for st in samples)
    return {
        "p50_ms": s["p50"],
        "p90_ms": s["p90"],
        "p99_ms": s["p99"],
        "max_ms": s["max"],
        "iterations_mean": (sum(st.iterations for st in samples) / len(samples))
        if samples
        else 0.0,
        "failures": sum(not st.success for st in samples),
        "ticks": len(samples),
    }


def combined(result: FlightResult) -> list[SolveStats]:
    """Per controlled tick, the MHE's and the MPC's statistics added together."""
    out = []
    for est, ctl in zip(result.estimator_stats, result.controller_stats, strict=True):
        if est is None or ctl is None:
            continue
        out.append(
            SolveStats(
                solve_time_ms=est.solve_time_ms + ctl.solve_time_ms,
                iterations=est.iterations + ctl.iterations,
                status="ok" if est.success and ctl.success else "failed",
                success=est.success and ctl.success,
            )
        )
    return out


def setup_backend(
    backend: str, params: VehicleParams, wind_map: WindField | None = None
) -> tuple[Any, Any, float]:
    """Build and set up one back end's pair; returns it with the setup time in seconds."""
    estimator, controller = make_pair(BACKENDS[backend], params, wind_map)
    t0 = time.perf_counter()
    estimator.setup()
    controller.setup()
    return estimator, controller, time.perf_counter() - t0


def bench_backend(
    pair: tuple[Any, Any, float], params: VehicleParams, flight: FlightSettings
) -> dict[str, Any]:
    """Fly the set-up pair once; its figures for the report."""
    estimator, controller, setup_s = pair
    t0 = time.perf_counter()
    result = run_flight(params, estimator, controller, flight)
    wall_s = time.perf_counter() - t0
    mhe = [s for s in result.estimator_stats if s is not None]
    mpc = [s for s in result.controller_stats if s is not None]
    return {
        "mhe": solve_stats(mhe),
        "mpc": solve_stats(mpc),
        "total": solve_stats(combined(result)),
        "closed_loop_cost": result.metrics.closed_loop_cost,
        "final_abs_y_m": abs(result.metrics.final_y_m),
        "exit_reason": result.exit_reason,
        "flight_s": result.metrics.duration_s,
        "max_abs_psi_deg": result.metrics.max_abs_psi_deg,
        "rmse_y_m": result.metrics.rmse_y_m,
        "setup_s": setup_s,
        "wall_s": wall_s,
        "counters": result.counters,
    }


def bench(backends: list[str], params: VehicleParams, flight: FlightSettings) -> dict[str, Any]:
    """The report: every back end set up first, then each flown."""
    report: dict[str, Any] = {
        "reference": REFERENCE,
        "fast": FAST,
        "backends": {},
        "flight": {"duration_s": flight.time_limit_s, "wind": flight.wind, "seed": flight.seed},
    }
    oracle = None
    if "map" in backends:
        exact = OracleWindMap.of(flight.wind, flight.arena, repeat_m=flight.wind_repeat_m)
        oracle = exact.gridded(flight.arena)
    pairs = {
        backend: setup_backend(backend, params, oracle if backend == "map" else None)
        for backend in backends
    }
    for backend, pair in pairs.items():
        report["backends"][backend] = bench_backend(pair, params, flight)
    ref, fast = report["backends"].get(REFERENCE), report["backends"].get(FAST)
    if ref and fast:
        report["ratio_fast_over_reference"] = {
            part: {
                key: (fast[part][key] / ref[part][key] if ref[part][key] else None)
                for key in ("p50_ms", "p99_ms")
            }
            for part in ("mhe", "mpc", "total")
        }
    if fast:
        # The machine may be shared: the same run's fast back end is the yardstick.
        report["ratio_over_fast"] = {
            name: {
                key: (entry["total"][key] / fast["total"][key] if fast["total"][key] else None)
                for key in ("p50_ms", "p99_ms")
            }
            for name, entry in report["backends"].items()
        }
    return report
