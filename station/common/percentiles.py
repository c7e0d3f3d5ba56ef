"""One percentile summary for every figure the station reports (solve times, tick lateness,
link latency): nearest rank, so each percentile is a value that was measured."""

from __future__ import annotations

import math
from collections.abc import Iterable


def percentile(sorted_values: list[float], q: float) -> float:
    """Nearest-rank percentile of an already sorted list (q in 0..1); NaN when it is empty."""
    if not sorted_values:
        return math.nan
    rank = max(1, math.ceil(q * len(sorted_values)))
    return sorted_values[min(rank, len(sorted_values)) - 1]


def summary(values: Iterable[float], quantiles: tuple[float, ...] = (0.5, 0.9, 0.99)) -> dict:
    """{"p50": ..., "p90": ..., "p99": ..., "max": ..., "mean": ..., "n": ...} of the values
    (the keys follow `quantiles`); NaN figures and n = 0 when there are none."""
    ordered = sorted(float(v) for v in values)
    out: dict[str, float] = {f"p{round(q * 100):d}": percentile(ordered, q) for q in quantiles}
    out["max"] = ordered[-1] if ordered else math.nan
    out["mean"] = math.fsum(ordered) / len(ordered) if ordered else math.nan
    out["n"] = len(ordered)
    return out
