"""Validation of the plant against recorded flights of the original RGBlimp (ABNODE's CSVs).

Each flight is replayed through the plant from its first recorded state with its recorded inputs
(propeller thrusts and gondola x, held between samples; ideal actuators, no wind), and the steady
state of the simulation is compared with the data's. "Steady state" is the last half of the
flight (the release transient is over by then in every flight): speed is the mean |v_b|, pitch
the mean θ, turn rate the least-squares slope of the unwrapped ψ against time.

The files have no time column; they are sampled at 60 Hz (MODEL.md). `sample_interval_s` checks
that from the data: the least-squares dt that maps R·v_b onto the position increments.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from sim_device.actuators import IDEAL_ACTUATORS, input_limits
from sim_device.dynamics import rotation_body_to_ned
from sim_device.plant import Plant, PlantError
from station.common.errors import UserError
from station.common.flight_csv import (
    INPUT_COLUMNS,
    MIN_SAMPLES,
    REQUIRED_COLUMNS,
    SAMPLE_RATE_HZ,
    STATE_COLUMNS,
    Flight,
    flight_files,
    load_flight,
)

__all__ = [
    "INPUT_COLUMNS",
    "METRICS",
    "MIN_SAMPLES",
    "REQUIRED_COLUMNS",
    "SAMPLE_RATE_HZ",
    "STATE_COLUMNS",
    "Flight",
    "compare",
    "flight_files",
    "inputs_outside_limits",
    "load_flight",
    "sample_interval_s",
    "simulate",
    "steady_state",
    "summarise",
    "validate_directory",
    "validate_flight",
]

SPEED_TOLERANCE = 0.15
PITCH_TOLERANCE_DEG = 2.0
TURN_TOLERANCE = 0.20
TURN_TOLERANCE_FLOOR_DPS = 2.0
METRICS = ("speed_mps", "pitch_deg", "turn_rate_dps")


def sample_interval_s(states: np.ndarray) -> float:
    """Least-squares dt with Δp ≈ dt · mean(R v_b) over consecutive samples."""
    p_dot = np.array([rotation_body_to_ned(s[3:6]) @ s[6:9] for s in states])
    mean_rate = 0.5 * (p_dot[1:] + p_dot[:-1])
    steps = np.diff(states[:, :3], axis=0)
    return float(np.sum(steps * mean_rate) / np.sum(mean_rate * mean_rate))


def inputs_outside_limits(params: Any, flight: Flight) -> int:
    """How many samples have an input outside the vehicle's limits (replayed as recorded)."""
    lower, upper = input_limits(params)
    return int(np.sum(np.any((flight.inputs < lower) | (flight.inputs > upper), axis=1)))


def simulate(params: Any, flight: Flight, sample_rate_hz: float = SAMPLE_RATE_HZ) -> np.ndarray:
    """The plant's trajectory at the data's sample times, from the first recorded state."""
    dt = 1.0 / sample_rate_hz
    plant = Plant(
        params,
        flight.states[0],
        u0=flight.inputs[0],
        actuator_params=IDEAL_ACTUATORS,
        max_substep_s=dt,
        enforce_limits=False,
    )
    out = np.empty_like(flight.states)
    out[0] = plant.state
    try:
        for k in range(1, len(out)):
            plant.command(flight.inputs[k - 1])
            out[k] = plant.step(dt)
    except PlantError as exc:
        raise UserError(f"{flight.file}: simulating line {k + 1}: {exc}") from None
    return out


def steady_state(states: np.ndarray, sample_rate_hz: float = SAMPLE_RATE_HZ) -> dict[str, float]:
    """Speed, pitch and turn rate over the last half of a trajectory."""
    half = states[len(states) // 2 :]
    t = np.arange(len(half)) / sample_rate_hz
    psi = np.unwrap(half[:, 5])
    return {
        "speed_mps": float(np.mean(np.linalg.norm(half[:, 6:9], axis=1))),
        "pitch_deg": math.degrees(float(np.mean(half[:, 4]))),
        "turn_rate_dps": math.degrees(float(np.polyfit(t, psi, 1)[0])),
    }


def compare(data: dict[str, float], sim: dict[str, float]) -> dict[str, Any]:
    speed_err = sim["speed_mps"] - data["speed_mps"]
    pitch_err = sim["pitch_deg"] - data["pitch_deg"]
    turn_err = sim["turn_rate_dps"] - data["turn_rate_dps"]
    turn_allowed = max(TURN_TOLERANCE * abs(data["turn_rate_dps"]), TURN_TOLERANCE_FLOOR_DPS)
    return {
        "errors": {
            "speed_mps": speed_err,
            "speed_rel": speed_err / data["speed_mps"],
            "pitch_deg": pitch_err,
            "turn_rate_dps": turn_err,
            "turn_rate_allowed_dps": turn_allowed,
        },
        "within": {
            "speed": abs(speed_err) <= SPEED_TOLERANCE * data["speed_mps"],
            "pitch": abs(pitch_err) <= PITCH_TOLERANCE_DEG,
            "turn_rate": abs(turn_err) <= turn_allowed,
        },
    }


def validate_flight(params: Any, path: Path) -> dict[str, Any]:
    flight = load_flight(path)
    data = steady_state(flight.states)
    sim = steady_state(simulate(params, flight))
    return {
        "file": flight.file,
        "samples": len(flight.states),
        "sample_interval_s": sample_interval_s(flight.states),
        "inputs_outside_limits": inputs_outside_limits(params, flight),
        "data": data,
        "sim": sim,
        **compare(data, sim),
    }


def summarise(flights: list[dict[str, Any]]) -> dict[str, Any]:
    n = len(flights)
    abs_err = {
        "speed_rel": [abs(f["errors"]["speed_rel"]) for f in flights],
        "pitch_deg": [abs(f["errors"]["pitch_deg"]) for f in flights],
        "turn_rate_dps": [abs(f["errors"]["turn_rate_dps"]) for f in flights],
    }
    intervals = [f["sample_interval_s"] for f in flights]
    return {
        "n": n,
        "within": {
            k: sum(f["within"][k] for f in flights) for k in ("speed", "pitch", "turn_rate")
        },
        "all_within": sum(all(f["within"].values()) for f in flights),
        "mean_abs_error": {k: float(np.mean(v)) for k, v in abs_err.items()},
        "max_abs_error": {k: float(np.max(v)) for k, v in abs_err.items()},
        "sample_interval_s": {"min": min(intervals), "max": max(intervals)},
        "steady_state": "last half of each flight",
        "targets": {
            "speed_rel": SPEED_TOLERANCE,
            "pitch_deg": PITCH_TOLERANCE_DEG,
            "turn_rate": f"max({TURN_TOLERANCE:.0%} of data, {TURN_TOLERANCE_FLOOR_DPS} deg/s)",
        },
    }


def validate_directory(params: Any, directory: Path) -> dict[str, Any]:
    """The report of `rgblimp validate-model`: {"flights": [...], "summary": {...}}."""
    if params.gondola is None:
        raise UserError(
            f"vehicle {params.name!r} has no [gondola]: the flight files record two propeller "
            "thrusts and a gondola position, so they replay only on a two-propeller vehicle "
            "such as 'rgblimp'"
        )
    flights = [validate_flight(params, path) for path in flight_files(directory)]
    return {"flights": flights, "summary": summarise(flights)}
