"""Mapping the sweep's pure per-item work over an executor, in chunks, results in order."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TypeVar

from psrverify.executor import Executor, executor_for, run_jobs

__all__ = ["Progress", "map_jobs"]

#: ``progress(done, total)``, in items.
Progress = Callable[[int, int], None]
T = TypeVar("T")
R = TypeVar("R")


def _apply(fn: Callable[[T], R], chunk: Sequence[T]) -> list[R]:
    """One executor job: ``fn`` over a chunk of items (jobs are chunks, not items: the
    4x4 box has 883,008 placements per task)."""
    return [fn(x) for x in chunk]


def map_jobs(
    fn: Callable[[T], R],
    items: Sequence[T],
    *,
    workers: int = 1,
    executor: Executor | None = None,
    progress: Progress | None = None,
    done: int = 0,
    total: int | None = None,
) -> list[R]:
    """``[fn(x) for x in items]``, in order, through :func:`psrverify.executor.run_jobs`
    (``executor``: local processes or a Dask cluster; default ``workers`` local
    processes); ``progress(done, total)`` in items as chunks finish."""
    items = list(items)
    total = len(items) + done if total is None else total
    if not items:
        return []
    runner = executor if executor is not None else executor_for(workers)
    size = max(1, len(items) // (16 * max(1, runner.workers)))
    chunks = [items[i : i + size] for i in range(0, len(items), size)]
    report = None if progress is None else (lambda d, t: progress(done + min(d * size, len(items)), total))
    results = run_jobs(_apply, fn, chunks, executor=runner, progress=report)
    return [r for chunk in results for r in chunk]
