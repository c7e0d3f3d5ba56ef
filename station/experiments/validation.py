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

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sim_device.actuators import IDEAL_ACTUATORS, input_limits
from sim_device.dynamics import rotation_body_to_ned
from sim_device.plant import Plant, PlantError
from station.common.errors import UserError

SAMPLE_RATE_HZ = 60.0
STATE_COLUMNS = (
    "p_1", "p_2", "p_3", "e_1", "e_2", "e_3",
    "vb_1", "vb_2", "vb_3", "wb_1", "wb_2", "wb_3",
)  # fmt: skip
INPUT_COLUMNS = ("Fl_series", "Fr_series", "rb_series_1")
REQUIRED_COLUMNS = (*STATE_COLUMNS, *INPUT_COLUMNS, "rb_series_2", "rb_series_3")
MIN_SAMPLES = 20

SPEED_TOLERANCE = 0.15
PITCH_TOLERANCE_DEG = 2.0
TURN_TOLERANCE = 0.20
TURN_TOLERANCE_FLOOR_DPS = 2.0
METRICS = ("speed_mps", "pitch_deg", "turn_rate_dps")


@dataclass(frozen=True)
class Flight:
    file: str
    states: np.ndarray
    """(n, 12): p, e, v_b, ω_b as recorded."""
    inputs: np.ndarray
    """(n, 3): F_left_n, F_right_n, gondola_x_m."""


def _number(text: str, path: Path, line: int, column: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise UserError(
            f"{path}: line {line}, column {column!r}: expected a number, got {text!r}"
        ) from None
    if not math.isfinite(value):
        raise UserError(
            f"{path}: line {line}, column {column!r}: expected a finite number, got {text!r}"
        )
    return value


def load_flight(path: Path) -> Flight:
    """Read one flight CSV strictly; every problem names the file, line and column."""
    try:
        with path.open(newline="", encoding="utf-8") as handle:
            rows = list(csv.reader(handle))
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: cannot read: {exc}") from None
    if not rows or not any(cell.strip() for cell in rows[0]):
        raise UserError(f"{path}: empty file; expected a header line naming the columns")
    header = [cell.strip() for cell in rows[0]]
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise UserError(
            f"{path}: line 1: missing column {missing[0]!r} "
            f"(required: {', '.join(REQUIRED_COLUMNS)})"
        )
    index = {name: header.index(name) for name in REQUIRED_COLUMNS}
    data = []
    for line, row in enumerate(rows[1:], start=2):
        if not row or all(not cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            raise UserError(
                f"{path}: line {line}: expected {len(header)} comma-separated values, "
                f"got {len(row)}"
            )
        data.append([_number(row[index[c]], path, line, c) for c in REQUIRED_COLUMNS])
    if len(data) < MIN_SAMPLES:
        raise UserError(
            f"{path}: {len(data)} data lines; expected at least {MIN_SAMPLES} samples at 60 Hz"
        )
    table = np.array(data)
    theta = table[:, STATE_COLUMNS.index("e_2")]
    if np.any(np.abs(theta) >= math.pi / 2 - 1e-3):
        line = int(np.flatnonzero(np.abs(theta) >= math.pi / 2 - 1e-3)[0]) + 2
        raise UserError(
            f"{path}: line {line}, column 'e_2': pitch {float(theta[line - 2])} rad; expected "
            "|θ| < π/2 (Euler angles in radians)"
        )
    n_state = len(STATE_COLUMNS)
    return Flight(path.name, table[:, :n_state], table[:, n_state : n_state + 3])


def flight_files(directory: Path) -> list[Path]:
    if not directory.exists():
        raise UserError(f"{directory}: no such directory")
    if not directory.is_dir():
        raise UserError(f"{directory}: not a directory; expected a directory of flight CSV files")
    files = sorted(directory.glob("*.csv"))
    if not files:
        raise UserError(f"{directory}: no .csv files; expected the recorded flights (flight_*.csv)")
    return files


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
