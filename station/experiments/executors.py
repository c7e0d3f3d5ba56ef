"""Where many independent flights run: this process, local worker processes, or a Dask cluster.

`run_all(fn, items, executor)` calls `fn(item)` for every item and returns the results in the
items' order, whatever ran them; `fn` must be a module-level function (it is pickled by
reference) and its results picklable. The results must not depend on the executor: every flight
here is a pure function of its item (its seeds), and the tests check the three executors agree.

- `Executor(jobs=1)`: in this process, one after the other.
- `Executor(jobs=N)`: N local worker processes (`concurrent.futures.ProcessPoolExecutor`); a
  worker keeps what it built (compiled solvers) for the items it runs next.
- `Executor(scheduler="tcp://HOST:8786")`: a Dask cluster (`distributed`, the optional extra
  `pip install 'rgblimp-station[dask]'`). Its workers need this package installed (the same
  version) and should run one thread each (`dask worker SCHEDULER --nthreads 1 --nworkers N`):
  the solvers are not shared between threads.

A progress bar goes to standard error (tqdm) when it is a terminal, or when asked.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any, TypeVar

from station.common.errors import UserError

T = TypeVar("T")
R = TypeVar("R")


def default_jobs() -> int:
    """Every core this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


@dataclass(frozen=True)
class Executor:
    jobs: int = 1
    scheduler: str | None = None
    """A Dask scheduler's address (tcp://HOST:PORT); None: local."""
    connect_timeout_s: float = 10.0

    def __post_init__(self) -> None:
        if self.jobs < 1:
            raise UserError(f"--jobs must be at least 1, got {self.jobs}")

    @property
    def name(self) -> str:
        if self.scheduler is not None:
            return f"dask {self.scheduler}"
        return "in-process" if self.jobs == 1 else f"local x{self.jobs}"

    def describe(self) -> dict[str, Any]:
        return {"kind": "dask" if self.scheduler else "local", "jobs": self.jobs,
                "scheduler": self.scheduler, "name": self.name}  # fmt: skip


def run_all(
    fn: Callable[[T], R],
    items: Sequence[T],
    executor: Executor,
    *,
    progress: bool | None = None,
    label: str = "flights",
) -> list[R]:
    """`[fn(item) for item in items]`, run where `executor` says; see the module docstring."""
    bar = _bar(len(items), progress, label)
    try:
        if executor.scheduler is not None:
            return _dask(fn, items, executor, bar)
        if executor.jobs == 1 or len(items) <= 1:
            results = []
            for item in items:
                results.append(fn(item))
                bar.update(1)
            return results
        out: list[Any] = [None] * len(items)
        with ProcessPoolExecutor(max_workers=min(executor.jobs, len(items))) as pool:
            futures = {pool.submit(fn, item): i for i, item in enumerate(items)}
            for future in as_completed(futures):
                out[futures[future]] = future.result()
                bar.update(1)
        return out
    finally:
        bar.close()


def _dask(fn: Callable[[T], R], items: Sequence[T], executor: Executor, bar: Any) -> list[R]:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError:
        raise UserError(
            "--scheduler needs Dask's distributed: pip install 'rgblimp-station[dask]'"
        ) from None
    try:
        client = Client(executor.scheduler, timeout=executor.connect_timeout_s)
    except (OSError, TimeoutError) as exc:
        raise UserError(
            f"--scheduler {executor.scheduler}: no Dask scheduler answered within "
            f"{executor.connect_timeout_s:g} s ({exc}); start one with `dask scheduler` and "
            "workers with `dask worker ADDRESS --nthreads 1`"
        ) from None
    try:
        # pure=False: every item is its own task even when two items are equal.
        futures = client.map(fn, list(items), pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        out: list[Any] = [None] * len(items)
        for future in dask_completed(futures):
            out[index[future.key]] = future.result()
            bar.update(1)
        return out
    finally:
        client.close()


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def close(self) -> None:
        pass


def _bar(total: int, progress: bool | None, label: str) -> Any:
    show = sys.stderr.isatty() if progress is None else progress
    if not show:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, unit=label[:-1] if label.endswith("s") else label, desc=label,
                file=sys.stderr, dynamic_ncols=True)  # fmt: skip
