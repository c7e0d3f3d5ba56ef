"""The arguments the commands over recorded flights share (validate-model, estimate-flights,
identify): the directory, the vehicle and how many of the flights."""

from __future__ import annotations

import argparse
from pathlib import Path

from station.common.errors import UserError


def add_flight_arguments(p: argparse.ArgumentParser, files: str, limit: bool = True) -> None:
    p.add_argument("directory", type=Path, metavar="DIR", help=f"directory of {files}")
    p.add_argument("--vehicle", default="rgblimp", help="vehicle name or .toml (default rgblimp)")
    if limit:
        p.add_argument("--limit", type=int, help="only the first N flights (in file name order)")


def check_limit(limit: int | None) -> None:
    if limit is not None and limit < 1:
        raise UserError(f"--limit must be at least 1, got {limit}")
