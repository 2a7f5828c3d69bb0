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

_WATCHED_PARENT: int | None = None


def _exit_with_parent(parent: int) -> None:
    """In a worker process: exit as soon as ``parent``, the command, is gone.

    A pool's workers outlive a SIGKILLed command (nothing tells them), finish every task
    already sent to them, writing into the command's abandoned temporary output, and
    then wait idle for minutes. A daemon thread here ends the worker within a second.
    """
    global _WATCHED_PARENT
    if os.getpid() == parent:  # joblib ran the task in the command itself (no pool)
        return
    if os.getppid() != parent:
        os._exit(1)
    if _WATCHED_PARENT == parent:
        return
    _WATCHED_PARENT = parent
    import threading
    import time

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="blindsearch-parent-watch", daemon=True).start()


def _pinned(fn: Callable[..., Any], args: tuple, parent: int | None = None) -> Any:
    if parent is not None:  # in a worker of the process ``parent``
        _exit_with_parent(parent)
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
    gen = runner(delayed(_pinned)(fn, t, os.getpid()) for t in tasks)
    return list(progress(gen, total=len(tasks), desc=desc, enabled=show_progress))
