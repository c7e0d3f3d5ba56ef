"""How a campaign scales with its executor: the same campaign on 1 process, N local workers and a
local Dask cluster, timed in one run, with the rows checked equal.

The Dask row starts a `distributed.LocalCluster` (worker processes, one thread each) on
127.0.0.1 for the measurement and stops it after; its start-up is timed apart from the flights
(`cluster_start_s`), since a lab's cluster is up before the campaign.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

from station.experiments import campaign as c
from station.experiments.executors import Executor, run_all


def _timed(specs: Sequence[c.TrialSpec], executor: Executor) -> tuple[float, list[dict[str, Any]]]:
    start = time.perf_counter()
    outcomes = run_all(c.fly_trial, specs, executor, progress=False)
    return time.perf_counter() - start, c.campaign_rows(outcomes)


def bench(specs: Sequence[c.TrialSpec], jobs: Sequence[int], dask_workers: int) -> dict[str, Any]:
    """{"flights", "runs": [{"executor", "workers", "elapsed_s", "flights_per_s",
    "speedup_vs_first", "same_rows"}], "cluster_start_s"} (the first run is the baseline)."""
    runs: list[dict[str, Any]] = []
    baseline_rows: list[dict[str, Any]] | None = None
    baseline_s: float | None = None

    def record(name: str, workers: int, elapsed: float, rows: list[dict[str, Any]]) -> None:
        nonlocal baseline_rows, baseline_s
        if baseline_rows is None:
            baseline_rows, baseline_s = rows, elapsed
        runs.append({
            "executor": name, "workers": workers, "elapsed_s": elapsed,
            "flights_per_s": len(specs) / elapsed,
            "speedup_vs_first": (baseline_s or elapsed) / elapsed,
            "same_rows": rows == baseline_rows,
        })  # fmt: skip

    for n in jobs:
        executor = Executor(jobs=n)
        elapsed, rows = _timed(specs, executor)
        record(executor.name, n, elapsed, rows)
    cluster_start = None
    if dask_workers > 0:
        from distributed import LocalCluster

        t0 = time.perf_counter()
        with LocalCluster(
            n_workers=dask_workers, threads_per_worker=1, processes=True, host="127.0.0.1",
            dashboard_address=None,
        ) as cluster:  # fmt: skip
            cluster_start = time.perf_counter() - t0
            elapsed, rows = _timed(specs, Executor(scheduler=cluster.scheduler_address))
            record(f"dask local cluster x{dask_workers}", dask_workers, elapsed, rows)
    return {"flights": len(specs), "runs": runs, "cluster_start_s": cluster_start}
