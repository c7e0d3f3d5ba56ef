"""Offline experiments on the simulation shells: the closed-loop comparison, the solver and
link benches, the performance bound, MPC and PID tuning, model validation on recorded flights,
the MHE on recorded flights, identification from recorded flights and flight logs."""

from __future__ import annotations

from station.experiments.bench import bench
from station.experiments.bound import bound_report
from station.experiments.compare import compare
from station.experiments.flight_estimation import estimate_directory
from station.experiments.identify_report import identify
from station.experiments.tuning import Outcome, pareto_front, search
from station.experiments.validation import validate_directory

__all__ = [
    "Outcome",
    "bench",
    "bound_report",
    "compare",
    "estimate_directory",
    "identify",
    "pareto_front",
    "search",
    "validate_directory",
]
