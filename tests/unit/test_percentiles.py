"""The one percentile summary (station/common/percentiles.py): nearest rank, measured values."""

from __future__ import annotations

import math

from station.common.percentiles import percentile, summary


def test_nearest_rank_gives_a_measured_value():
    values = list(range(1, 101))  # 1..100
    assert percentile(values, 0.5) == 50 and percentile(values, 0.99) == 99
    assert percentile(values, 1.0) == 100 and percentile(values, 0.0) == 1
    assert percentile([7.0], 0.99) == 7.0


def test_summary_names_its_quantiles_and_handles_no_values():
    s = summary([3.0, 1.0, 2.0, 10.0], (0.5, 0.9))
    assert s == {"p50": 2.0, "p90": 10.0, "max": 10.0, "mean": 4.0, "n": 4}
    empty = summary([])
    assert empty["n"] == 0 and all(math.isnan(empty[k]) for k in ("p50", "p90", "p99", "max"))
