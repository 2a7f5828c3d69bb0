"""Runs as independent tasks, mapped over worker processes.

Each task is a plain function of plain arguments (picklable), seeded on its own, so that
the same list of tasks runs unchanged in one process, in a local process pool (joblib's
loky backend) or, later, on a Dask cluster. BLAS is pinned to one thread inside each
worker: on this kind of machine two BLAS threads make the hot loops slower, and
parallelism comes from processes instead.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any

from blindsearch.progress import progress


def _pinned(fn: Callable[..., Any], args: tuple) -> Any:
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):
        return fn(*args)


def resolve_workers(workers: int | None) -> int:
    """``None`` or ``0`` -> all cores; a negative number -> cores + 1 + n (joblib style)."""
    n = os.cpu_count() or 1
    if not workers:
        return n
    if workers < 0:
        return max(1, n + 1 + workers)
    return workers


def map_tasks(fn: Callable[..., Any], tasks: Sequence[tuple], workers: int | None = 1,
              desc: str = "", show_progress: bool | None = None) -> list[Any]:
    """Call ``fn(*task)`` for every task, in order, returning the results in order.

    ``workers=1`` runs in this process (easiest to debug and profile); more uses joblib's
    loky process pool. A progress bar is shown on a terminal.
    """
    workers = resolve_workers(workers)
    tasks = list(tasks)
    if workers == 1 or len(tasks) <= 1:
        return [_pinned(fn, t) for t in progress(tasks, total=len(tasks), desc=desc,
                                                  enabled=show_progress)]
    from joblib import Parallel, delayed

    runner = Parallel(n_jobs=min(workers, len(tasks)), backend="loky", return_as="generator")
    gen = runner(delayed(_pinned)(fn, t) for t in tasks)
    return list(progress(gen, total=len(tasks), desc=desc, enabled=show_progress))
