"""Solve times and closed-loop cost of the MHE + MPC back ends on the model loop (development).

    taskset -c 1 python -m station.control_bench --duration 8 --backends fast,dompc

Flies the same seeded flight (station.modelloop: the controller's own model as plant, pose
noise 0.8 mm / 0.1° RMS, released at rest at 1.5 m altitude like the paper's start, a 1.0 m/s
crosswind from t = 0.5 s) once per back end in one process
and prints p50/p90/p99/max of the MHE, the MPC and their sum per tick, the closed-loop cost,
and the fast/reference ratios. The real bench on the numpy plant is `rgblimp bench`.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from station import ocp
from station.mhe import Mhe
from station.modelloop import FlightRecord, ModelFlight, fly
from station.mpc import Mpc
from station.ocp import MheSettings, MpcSettings, SolverSettings
from station.vehicle import load_vehicle


def _summary(samples_ms: list[float], iterations: list[int], ok: list[bool]) -> dict:
    a = np.asarray(samples_ms)
    return {
        "p50_ms": float(np.percentile(a, 50)),
        "p90_ms": float(np.percentile(a, 90)),
        "p99_ms": float(np.percentile(a, 99)),
        "max_ms": float(a.max()),
        "iterations_mean": float(np.mean(iterations)),
        "failures": int(sum(not o for o in ok)),
    }


def run_backend(backend: str, flight: ModelFlight) -> tuple[dict, FlightRecord]:
    params = load_vehicle("rgblimp-q")
    solver = SolverSettings(backend=backend)
    mpc_settings = MpcSettings(solver=solver)
    mhe, mpc = Mhe(params, MheSettings(solver=solver)), Mpc(params, mpc_settings)
    mhe.setup()
    mpc.setup()
    rec = fly(params, mhe, mpc, flight)
    total = [a + b for a, b in zip(rec.mhe_ms, rec.mpc_ms, strict=True)]
    both_ok = [a and b for a, b in zip(rec.mhe_ok, rec.mpc_ok, strict=True)]
    iters = [a + b for a, b in zip(rec.mhe_iters, rec.mpc_iters, strict=True)]
    weights, x_des = ocp.mpc_state_weights(mpc_settings), ocp.mpc_reference(mpc_settings)
    report = {
        "mhe": _summary(rec.mhe_ms, rec.mhe_iters, rec.mhe_ok),
        "mpc": _summary(rec.mpc_ms, rec.mpc_iters, rec.mpc_ok),
        "total": _summary(total, iters, both_ok),
        "closed_loop_cost": rec.tracking_cost(weights, x_des),
        "final_abs_y_m": float(abs(rec.x_true[-1, 1])),
    }
    return report, rec


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=8.0, help="flight length, s")
    parser.add_argument("--backends", default="fast,dompc", help="comma-separated, fast first")
    parser.add_argument("--wind", type=float, default=1.0, help="crosswind (+y), m/s")
    parser.add_argument(
        "--start-speed", type=float, default=0.0, help="forward speed at t = 0, m/s (0: released)"
    )
    args = parser.parse_args(argv)
    flight = ModelFlight(
        duration_s=args.duration,
        wind_ned_mps=(0.0, args.wind, 0.0),
        wind_start_s=0.5,
        start_speed_mps=args.start_speed,
    )
    backends = args.backends.split(",")
    out: dict = {"backends": {}}
    records = {}
    for name in backends:
        out["backends"][name], records[name] = run_backend(name, flight)
    if len(backends) == 2:
        fast, ref = (out["backends"][b] for b in backends)
        out["ratio_fast_over_reference"] = {
            part: {k: fast[part][k] / ref[part][k] for k in ("p50_ms", "p99_ms", "max_ms")}
            for part in ("mhe", "mpc", "total")
        }
        out["closed_loop_cost_rel_diff"] = (
            fast["closed_loop_cost"] - ref["closed_loop_cost"]
        ) / ref["closed_loop_cost"]
        a, b = (records[n] for n in backends)
        out["max_command_diff_si"] = np.abs(a.u - b.u).max(axis=0).tolist()
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
