"""Closed-loop traces of the lockstep flights, frozen so that a change shows which numbers move.

    python -m tests.traces.make_traces make DIR        # fly the six flights, write DIR/*.npz
    python -m tests.traces.make_traces compare A B     # what differs between two such folders

The six flights: open loop, PID and the fast MHE-MPC, each in calm air and in the 1.0 m/s
crosswind, seed 0, the paper's arena (DESIGN.md example 12). `before-core/` holds the traces of
the lockstep runner before the flight core was shared with the real-time station (frozen at
073ad94; which numbers moved and why: docs/experiments.md, Flight core merge); `current/` holds
what the code flies now, and tests/integration/test_traces.py checks that it still does.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

CONTROLLERS = ("open-loop", "pid", "mhe-mpc-fast")
WINDS = ("calm", "crosswind-1.0")
SEED = 0


def flight_name(controller: str, wind: str) -> str:
    return f"{controller}__{wind}"


def fly(controller: str, wind: str) -> dict[str, np.ndarray]:
    """One lockstep flight as arrays (the keys every trace file has)."""
    from station.flight.catalogue import make_pair
    from station.params.vehicle import load_vehicle
    from station.simulation.lockstep import FlightSettings, run_flight

    params = load_vehicle("rgblimp-q")
    estimator, ctl = make_pair(controller, params)
    estimator.setup()
    ctl.setup()
    result = run_flight(params, estimator, ctl, FlightSettings(wind=wind, seed=SEED))
    metrics = result.metrics.as_dict()
    return {
        "t_s": result.t_s,
        "x_true": result.x_true,
        "x_hat": result.x_hat,
        "wind_true_ned_mps": result.wind_true_ned_mps,
        "wind_hat_ned_mps": result.wind_hat_ned_mps,
        "u": result.u,
        "controlled": result.controlled,
        "exit_reason": np.array(result.exit_reason),
        "metrics_json": np.array(json.dumps(metrics)),
    }


def make(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for controller in CONTROLLERS:
        for wind in WINDS:
            trace = fly(controller, wind)
            np.savez_compressed(out / f"{flight_name(controller, wind)}.npz", **trace)
            print(f"{flight_name(controller, wind)}: {summary(trace)}", file=sys.stderr)


def load(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def summary(trace: dict[str, np.ndarray]) -> str:
    m = json.loads(str(trace["metrics_json"]))
    return (
        f"{str(trace['exit_reason'])} after {len(trace['t_s'])} ticks, final y"
        f" {m['final_y_m']:+.3f} m, max |psi| {m['max_abs_psi_deg']:.2f} deg,"
        f" cost {m['closed_loop_cost']:.1f}"
    )


def differences(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> list[str]:
    """In words: where trace b departs from trace a (empty when they are the same flight)."""
    out = []
    if str(a["exit_reason"]) != str(b["exit_reason"]):
        out.append(f"exit {a['exit_reason']} -> {b['exit_reason']}")
    if len(a["t_s"]) != len(b["t_s"]):
        out.append(f"ticks {len(a['t_s'])} -> {len(b['t_s'])}")
    n = min(len(a["t_s"]), len(b["t_s"]))
    for key in ("u", "x_true"):
        diff = np.abs(a[key][:n] - b[key][:n]).max(axis=1)
        moved = np.flatnonzero(diff > 1e-9)
        if moved.size:
            k = int(moved[0])
            out.append(
                f"{key} first differs at tick {k} (t = {a['t_s'][k]:.3f} s), max diff"
                f" {diff.max():.3g}"
            )
    ma, mb = (json.loads(str(t["metrics_json"])) for t in (a, b))
    for key, va in ma.items():
        vb = mb[key]
        if not math.isclose(va, vb, rel_tol=1e-9, abs_tol=1e-12) and not (va != va and vb != vb):
            out.append(f"{key} {va:.4g} -> {vb:.4g}")
    return out


def compare(before: Path, after: Path) -> int:
    changed = 0
    for controller in CONTROLLERS:
        for wind in WINDS:
            name = flight_name(controller, wind)
            a, b = load(before / f"{name}.npz"), load(after / f"{name}.npz")
            diffs = differences(a, b)
            changed += bool(diffs)
            print(f"{name}: " + ("same flight" if not diffs else "; ".join(diffs)))
    return changed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="op", required=True)
    sub.add_parser("make").add_argument("out", type=Path)
    cmp = sub.add_parser("compare")
    cmp.add_argument("before", type=Path)
    cmp.add_argument("after", type=Path)
    args = parser.parse_args(argv)
    if args.op == "make":
        make(args.out)
        return 0
    compare(args.before, args.after)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
