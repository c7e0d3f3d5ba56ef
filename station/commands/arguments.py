"""Readings of command-line values that several commands take, each a worded UserError."""

from __future__ import annotations

from station.common.errors import UserError


def seed_list(text: str) -> list[int]:
    """`--seeds` as comma-separated non-negative integers (0,1,2)."""
    try:
        seeds = [int(part) for part in text.split(",")]
    except ValueError:
        seeds = []
    if not seeds or any(s < 0 for s in seeds):
        raise UserError(f"--seeds {text!r}: expected non-negative integers like 0,1,2")
    return seeds
