"""The shared dataset's flight CSV format (the original RGBlimp's recorded flights, ABNODE's CSVs).

One file per flight: a header line naming the columns, then one line per sample at 60 Hz (there
is no time column; MODEL.md). The state columns are the 12-state layout of MODEL.md in NED:
p_1..p_3 the position (m, NED: z down), e_1..e_3 the Euler angles φ, θ, ψ (rad, ZYX), vb_1..vb_3
the body velocity (m/s, FRD) and wb_1..wb_3 the body rates (rad/s); the inputs are the two
propeller thrusts Fl_series, Fr_series (N) and the gondola position rb_series_1 (m).
`load_flight` reads one strictly: every problem names the file, line and column.

It sits in the lowest room (standard library and numpy only) because two rooms read it: the model
validation and identification experiments (station/experiments) and the replay mocap source
(station/mocap/replay.py), which ranks below them. station.experiments.validation re-exports it.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from station.common.errors import UserError

SAMPLE_RATE_HZ = 60.0
STATE_COLUMNS = (
    "p_1", "p_2", "p_3", "e_1", "e_2", "e_3",
    "vb_1", "vb_2", "vb_3", "wb_1", "wb_2", "wb_3",
)  # fmt: skip
INPUT_COLUMNS = ("Fl_series", "Fr_series", "rb_series_1")
REQUIRED_COLUMNS = (*STATE_COLUMNS, *INPUT_COLUMNS, "rb_series_2", "rb_series_3")
MIN_SAMPLES = 20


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
