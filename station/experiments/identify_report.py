"""`rgblimp identify`'s whole run: read the flights, split, fit, write the vehicle file, judge.

A directory may hold the dataset's CSV flights (the original RGBlimp's) and the station's own
MCAP flight logs (`*.mcap`) side by side. Logs with applied values first give the actuators'
time constants (station.experiments.log_flights.fit_actuators); then every flight, CSV or log,
goes into the aerodynamic fit (station.experiments.identification), trained on one half and
judged on the other (`split_flights`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from station.common.errors import UserError
from station.common.flight_csv import Flight, load_flight
from station.experiments import identification as ident
from station.experiments.log_flights import (
    LoggedFlight,
    as_flight,
    fit_actuators,
    read_flight_log,
    with_actuators,
)
from station.params.vehicle import VehicleParams
from station.params.vehicle_file import write_vehicle

OPTIMISER = "scipy.optimize.least_squares (trust-region reflective, forward-difference Jacobian)"


def flight_sources(directory: Path) -> tuple[list[Path], list[Path]]:
    """(CSV files, MCAP logs) in `directory`; a UserError says what is missing."""
    if not directory.exists():
        raise UserError(f"{directory}: no such directory")
    if not directory.is_dir():
        raise UserError(f"{directory}: not a directory; expected a directory of recorded flights")
    csvs, logs = sorted(directory.glob("*.csv")), sorted(directory.glob("*.mcap"))
    if not csvs and not logs:
        raise UserError(
            f"{directory}: no .csv or .mcap files; expected recorded flights (the dataset's "
            "flight_*.csv, or flight logs from `rgblimp fly --log`)"
        )
    return csvs, logs


def _notes(params: VehicleParams, fitted: dict[str, float], fit: ident.FitResult) -> dict:
    notes: dict[str, list[str]] = {}
    for name, value in fitted.items():
        p = ident.PARAMETERS[name]
        notes.setdefault(f"{p.table}.{p.field}", []).append(
            f"[{p.index}] identified {value:.6g} ± {fit.sigma[name]:.2g} "
            f"(was {fit.nominal[name]:.6g})"
        )
    return {k: "; ".join(v) for k, v in notes.items()}


def identify(
    params: VehicleParams,
    directory: Path,
    out: Path,
    names: Sequence[str] = ident.DEFAULT_PARAMETERS,
    split: str = "alternate",
    max_evaluations: int = 20,
    limit: int | None = None,
    command: str = "rgblimp identify",
) -> dict[str, Any]:
    """The report of `rgblimp identify` (and the vehicle file written to `out`)."""
    if out.suffix != ".toml":
        raise UserError(f"{out}: --out must name a .toml file (--vehicle FILE reads it by that)")
    if not out.parent.is_dir():
        raise UserError(f"{out}: the directory {out.parent} does not exist")
    csvs, log_paths = flight_sources(directory)
    if csvs and params.gondola is None:
        raise UserError(
            f"vehicle {params.name!r} has no [gondola]: the CSV flights record two propeller "
            "thrusts and a gondola position, the inputs of a two-propeller vehicle such as "
            "'rgblimp'"
        )
    paths = [*csvs, *log_paths][:limit] if limit else [*csvs, *log_paths]
    csv_flights = [load_flight(p) for p in paths if p.suffix == ".csv"]
    logs: list[LoggedFlight] = [read_flight_log(p) for p in paths if p.suffix == ".mcap"]
    actuators: dict[str, Any] = (
        fit_actuators(params, logs)
        if logs
        else {
            "identified": False,
            "reason": "no flight log; the CSV flights hold constant inputs and no commands",
        }
    )
    base = with_actuators(params, actuators["lags"]) if actuators["identified"] else params
    flights: list[Flight] = [*csv_flights, *(as_flight(base, g) for g in logs)]
    train, held = ident.split_flights(flights, split)
    fit = ident.fit(base, train, names, max_evaluations)
    identified = dataclasses.replace(
        ident.with_values(base, fit.values),
        name=out.stem,
        description=f"{params.description}, refitted to {len(train)} recorded flights",
    )
    notes = _notes(params, fit.values, fit)
    if actuators["identified"]:
        for key, value in actuators["values"].items():
            notes[f"actuators.{key}"] = (
                f"identified {value:.4g} (was {actuators['nominal'][key]:.4g})"
            )
    header = (
        f"Vehicle {params.name!r} identified by `{command}`",
        f"({OPTIMISER}) on {len(train)} of {len(flights)} flights in {directory}",
        f"(split {split!r}; held out: {len(held)} flights, listed in the command's report).",
        "Every value not marked 'identified' is the base vehicle file's; see its sources.",
    )
    write_vehicle(identified, out, header, notes)
    rows = []
    held_files = {f.file for f in held}
    for f in flights:
        row = ident.judge_flight(params, identified, f)
        row["set"] = "held-out" if f.file in held_files else "train"
        rows.append(row)
    summary = ident.summarise(rows)
    actuator_report = {k: v for k, v in actuators.items() if k != "lags"}
    return {
        "vehicle": params.name,
        "out": str(out),
        "optimiser": OPTIMISER,
        "parameters": [
            {
                "name": n,
                "key": ident.PARAMETERS[n].key,
                "label": ident.PARAMETERS[n].label,
                "nominal": fit.nominal[n],
                "identified": fit.values[n],
                "standard_error": fit.sigma[n],
            }
            for n in names
        ],
        "actuators": actuator_report,
        "split": {
            "rule": split,
            "train": [f.file for f in train],
            "held_out": [f.file for f in held],
        },
        "fit": {
            "cost_nominal": fit.cost_nominal,
            "cost": fit.cost,
            "evaluations": fit.evaluations,
            "status": fit.status,
            "seconds": fit.seconds,
        },
        "flights": rows,
        "groups": ident.groups(rows),
        "summary": summary,
        "targets": ident.targets(summary),
    }
