"""The station's MHE over recorded flights: what it estimates where the air was still.

Each flight of the CSV dataset (station.common.flight_csv reads it: 60 Hz, NED, body
velocity) is fed to the estimator the station flies (`make_estimator("mhe-fast")`, the paper's
settings: Δt = 25 ms, N = 20) exactly as the flight core would feed it, one tick every 25 ms:

- the pose at the tick's time, [p, e] interpolated linearly between the two 60 Hz samples around
  it (every second tick falls on a sample), with ψ unwrapped like the mocap adapter does;
- the inputs that acted over the interval before the tick, in the vehicle's own input order. The
  original RGBlimp's model takes [F_left_n, F_right_n, gondola_x_m] natively
  (station.model.dynamics; `VehicleParams.input_names`), so the recorded `Fl_series`,
  `Fr_series`, `rb_series_1` go in unchanged: no mapping onto the continuum arm's [F, δx, δy] is
  needed or made. The recorded values are what the propellers and the gondola did (ABNODE's
  inputs, constant over each flight), so there is no actuator model in between.

The room was still, so every wind the MHE reports is model error made visible: the force the
model misses, expressed as the airflow that would explain it. Its components in the body frame
(rotated with the recorded attitude) say which force: along x_b drag or thrust, along z_b lift
and buoyancy, along y_b the side force. Figures are taken once the window is full (the first
N ticks start the estimator from rest and are left out); the velocity error is the estimated
body velocity against the recorded one at the tick's time (interpolated the same way), as
RMSE of the vector error.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from firmware_protocol.state import V_BODY
from sim_device.dynamics import rotation_body_to_ned
from station.common.errors import UserError
from station.common.flight_csv import SAMPLE_RATE_HZ, Flight, flight_files, load_flight
from station.common.lifecycle import Estimator
from station.experiments.validation import simulate
from station.flight.catalogue import make_estimator
from station.params.vehicle import VehicleParams
from station.problems.ocp import MheSettings

ESTIMATOR = "mhe-fast"


def _interpolate(values: np.ndarray, index: float) -> np.ndarray:
    i = min(int(math.floor(index)), len(values) - 2)
    frac = index - i
    return (1.0 - frac) * values[i] + frac * values[i + 1]


def _held(values: np.ndarray, start: float, stop: float) -> np.ndarray:
    """The mean of a zero-order-hold 60 Hz series over [start, stop] (sample indices)."""
    edges = np.arange(math.floor(start), math.ceil(stop) + 1, dtype=float)
    edges = np.clip(edges, start, stop)
    widths = np.diff(edges)
    rows = np.minimum(np.floor(edges[:-1]).astype(int), len(values) - 1)
    if widths.sum() <= 0:
        return values[min(int(start), len(values) - 1)].copy()
    return (widths[:, None] * values[rows]).sum(axis=0) / widths.sum()


def replay(
    estimator: Estimator, flight: Flight, dt_s: float, sample_rate_hz: float = SAMPLE_RATE_HZ
) -> dict[str, np.ndarray]:
    """Run an estimator that is set up over one flight; per tick: time, x̂, ŵ, success, the
    recorded body velocity and attitude at the tick."""
    states = flight.states.copy()
    states[:, 5] = np.unwrap(states[:, 5])  # as the mocap adapter: ψ continuous through ±180°
    duration_s = (len(states) - 1) / sample_rate_hz
    ticks = int(math.floor(duration_s / dt_s + 1e-9)) + 1
    t = np.arange(ticks) * dt_s
    x_hat = np.empty((ticks, 12))
    wind = np.empty((ticks, 3))
    ok = np.empty(ticks, dtype=bool)
    statuses: list[str] = []
    recorded = np.empty((ticks, 12))
    for k in range(ticks):
        index = t[k] * sample_rate_hz
        recorded[k] = _interpolate(states, index)
        start = max(0.0, (t[k] - dt_s) * sample_rate_hz)
        u = _held(flight.inputs, start, index) if k else flight.inputs[0].copy()
        est = estimator.step(recorded[k, :6], u, float(t[k]))
        x_hat[k], wind[k], ok[k] = est.x, est.wind_ned_mps, est.stats.success
        if not est.stats.success:
            statuses.append(est.stats.status)
    return {
        "t_s": t,
        "x_hat": x_hat,
        "wind_ned_mps": wind,
        "success": ok,
        "recorded": recorded,
        "statuses": np.array(statuses, dtype=object),
    }


def flight_figures(trace: dict[str, np.ndarray], horizon: int) -> dict[str, Any]:
    """The figures of one replayed flight, from the first full window on."""
    sel = slice(horizon, None)
    wind = trace["wind_ned_mps"][sel]
    rec = trace["recorded"][sel]
    speed = np.linalg.norm(wind, axis=1)
    wind_body = np.array(
        [rotation_body_to_ned(e).T @ w for e, w in zip(rec[:, 3:6], wind, strict=True)]
    )
    v_err = trace["x_hat"][sel][:, V_BODY] - rec[:, V_BODY]
    return {
        "ticks": int(len(trace["t_s"])),
        "judged_ticks": int(len(speed)),
        "wind_mean_mps": float(np.mean(speed)),
        "wind_p95_mps": float(np.percentile(speed, 95)),
        "wind_body_mean_mps": [float(v) for v in wind_body.mean(axis=0)],
        "velocity_rmse_mps": float(np.sqrt(np.mean(np.sum(v_err**2, axis=1)))),
        "velocity_rmse_axes_mps": [float(v) for v in np.sqrt(np.mean(v_err**2, axis=0))],
        "failures": int(np.sum(~trace["success"])),
        "failure_statuses": sorted({str(s) for s in trace["statuses"]}),
    }


def _kind(file: str) -> str:
    """The dataset's two kinds (MODEL.md): flight_121..140 straight, the others spirals."""
    digits = "".join(c for c in Path(file).stem if c.isdigit())
    return "straight" if digits and 121 <= int(digits) <= 140 else "spiral"


def summarise(flights: list[dict[str, Any]]) -> dict[str, Any]:
    def block(rows: list[dict[str, Any]]) -> dict[str, Any]:
        if not rows:
            return {"n": 0}
        return {
            "n": len(rows),
            "wind_mean_mps": float(np.mean([f["wind_mean_mps"] for f in rows])),
            "wind_p95_mps_max": float(np.max([f["wind_p95_mps"] for f in rows])),
            "wind_body_mean_mps": [
                float(v) for v in np.mean([f["wind_body_mean_mps"] for f in rows], axis=0)
            ],
            "velocity_rmse_mps": float(np.mean([f["velocity_rmse_mps"] for f in rows])),
            "velocity_rmse_mps_max": float(np.max([f["velocity_rmse_mps"] for f in rows])),
            "failures": int(sum(f["failures"] for f in rows)),
        }

    return {
        **block(flights),
        "by_kind": {
            k: block([f for f in flights if f["kind"] == k]) for k in ("straight", "spiral")
        },
        "flights_with_failures": sum(1 for f in flights if f["failures"]),
        "judged": "from the first full window (N ticks) on",
    }


def estimate_directory(
    params: VehicleParams,
    directory: Path,
    settings: MheSettings | None = None,
    limit: int | None = None,
    simulated: bool = False,
) -> dict[str, Any]:
    """The report of `rgblimp estimate-flights`: {"flights": [...], "summary": {...}}.

    `simulated`: each flight is replaced by the plant's replay of it (its first recorded state,
    its inputs: what `rgblimp validate-model` simulates), data the model explains exactly; the
    wind then seen is the estimator's own floor (interpolation, its 25 ms RK4 step)."""
    if params.gondola is None:
        raise UserError(
            f"vehicle {params.name!r} has no [gondola]: the flight files record two propeller "
            "thrusts and a gondola position, the inputs of a two-propeller vehicle such as "
            "'rgblimp' (a continuum-arm vehicle's [F, δx, δy] cannot be made from them)"
        )
    files = flight_files(directory)
    flights_in = [load_flight(p) for p in (files[:limit] if limit else files)]
    if simulated:
        flights_in = [Flight(f.file, simulate(params, f), f.inputs) for f in flights_in]
    settings = settings or MheSettings()
    estimator = make_estimator(ESTIMATOR, params, settings)
    estimator.setup()
    rows = []
    for flight in flights_in:
        estimator.reset()  # type: ignore[attr-defined]
        trace = replay(estimator, flight, settings.dt_s)
        rows.append(
            {"file": flight.file, "kind": _kind(flight.file)}
            | flight_figures(trace, settings.horizon)
        )
    return {
        "vehicle": params.name,
        "estimator": ESTIMATOR,
        "data": "the plant's replay of each flight" if simulated else "as recorded",
        "flights": rows,
        "summary": summarise(rows),
    }
