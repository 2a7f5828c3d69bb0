"""Runs as independent tasks, mapped over worker processes.

Each task is a plain function of plain arguments (picklable), seeded on its own, so that
the same list of tasks runs unchanged in one process, in a local process pool (joblib's
loky backend) or on a Dask distributed cluster (:func:`iter_tasks` with ``cluster=``).
BLAS is pinned to one thread inside each worker: on this kind of machine two BLAS threads
make the hot loops slower, and parallelism comes from processes instead.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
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
    loky process pool (:func:`iter_tasks`). A progress bar is shown on a terminal.
    """
    tasks = list(tasks)
    out: list[Any] = [None] * len(tasks)
    for i, result in progress(iter_tasks(fn, tasks, workers), total=len(tasks), desc=desc,
                              enabled=show_progress):
        out[i] = result
    return out


def iter_tasks(fn: Callable[..., Any], tasks: Sequence[tuple], workers: int | None = 1,
               cluster: str | None = None) -> Iterator[tuple[int, Any]]:
    """Call ``fn(*task)`` for every task and yield ``(index, result)`` as each finishes
    (in completion order), so that a caller can store each result at once.

    ``cluster`` (``tcp://host:port``) sends the tasks to that Dask distributed scheduler
    (``pip install 'blindsearch[cluster]'``) instead of local processes; its workers need
    blindsearch installed. Each task is pinned to one BLAS thread wherever it runs.
    """
    tasks = list(tasks)
    if cluster is not None:
        yield from _iter_dask(fn, tasks, cluster)
        return
    workers = resolve_workers(workers)
    if workers == 1 or len(tasks) <= 1:
        for i, t in enumerate(tasks):
            yield i, _pinned(fn, t)
        return
    from joblib import Parallel, delayed

    runner = Parallel(n_jobs=min(workers, len(tasks)), backend="loky",
                      return_as="generator_unordered")
    yield from runner(delayed(_indexed)(fn, i, t, os.getpid()) for i, t in enumerate(tasks))


def _indexed(fn: Callable[..., Any], i: int, task: tuple, parent: int | None) -> tuple[int, Any]:
    return i, _pinned(fn, task, parent)


def dask_client(address: str) -> Any:
    """A :class:`distributed.Client` of the scheduler at ``address``; :class:`BadInput` when
    Dask is not installed or the scheduler cannot be reached within 10 s."""
    from blindsearch.errors import BadInput

    try:
        from distributed import Client
    except ImportError:
        raise BadInput("--cluster needs Dask distributed: pip install "
                       "'blindsearch[cluster]'") from None
    try:
        return Client(address, timeout="10s")
    except (OSError, TimeoutError, ValueError) as e:
        raise BadInput(f"cannot reach the Dask scheduler at {address}: {e}",
                       where="option --cluster") from None


def _iter_dask(fn: Callable[..., Any], tasks: list[tuple], address: str
               ) -> Iterator[tuple[int, Any]]:
    from distributed import as_completed

    client = dask_client(address)
    try:
        futures = client.map(_indexed, [fn] * len(tasks), range(len(tasks)), tasks,
                             [None] * len(tasks), pure=False)
        for fut in as_completed(futures):
            yield fut.result()
            fut.release()
    finally:
        client.close()
