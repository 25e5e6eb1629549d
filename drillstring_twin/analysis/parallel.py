"""Independent tasks on every local core, or unchanged on a Dask distributed cluster.

Heavy sweeps (basins of attraction, boundaries for many pipe counts) are lists of
independent tasks: a picklable module-level function applied to picklable arguments.
:func:`run_tasks` yields ``(index, result)`` pairs as tasks finish, so that a caller can
show progress and, when interrupted (``KeyboardInterrupt``), keep every result it has
already received; the tasks not yet finished are cancelled.

Where the work runs (:class:`Executor`):

- ``scheduler`` set (``"tcp://host:port"``): on that Dask distributed cluster, through a
  ``distributed.Client`` (the optional extra ``dask[distributed]``, pinned in
  ``requirements/dev.txt``);
- else ``local="processes"``: a pool of ``workers`` processes (default: every core),
  started with ``spawn`` (the numba OpenMP runtime is not safe to fork);
- else ``local="inline"``: one after the other in this process. Right for tasks whose
  kernel already runs on every core (``model.advance_batch`` is numba-parallel).
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any, Literal, TypeVar

from ..model import ParameterError

T = TypeVar("T")
R = TypeVar("R")

LocalMode = Literal["processes", "inline"]


@dataclass(frozen=True)
class Executor:
    """Where tasks run: a Dask scheduler address, or local processes / inline."""

    scheduler: str | None = None
    local: LocalMode = "processes"
    workers: int | None = None

    def __post_init__(self) -> None:
        if self.scheduler is not None and (
            not isinstance(self.scheduler, str) or not self.scheduler.strip()
        ):
            raise ParameterError(f"the scheduler address must be a string, got {self.scheduler!r}")
        if self.local not in ("processes", "inline"):
            raise ParameterError(f"local must be 'processes' or 'inline', got {self.local!r}")
        if self.workers is not None and (
            isinstance(self.workers, bool) or not isinstance(self.workers, int) or self.workers < 1
        ):
            raise ParameterError(f"workers must be an integer >= 1, got {self.workers!r}")

    @property
    def local_workers(self) -> int:
        """Number of local worker processes: ``workers`` or every core."""
        return self.workers or os.cpu_count() or 1

    def describe(self) -> str:
        """Where the tasks run, for progress messages and file metadata."""
        if self.scheduler is not None:
            return f"dask scheduler {self.scheduler}"
        if self.local == "inline":
            return "this process (kernel parallel on every core)"
        return f"{self.local_workers} local processes"


def run_tasks(
    function: Callable[[T], R], tasks: Sequence[T], executor: Executor | None = None
) -> Iterator[tuple[int, R]]:
    """Apply ``function`` to every task; yield ``(task index, result)`` as each finishes.

    A task that raises makes the iteration raise that error (the remaining tasks are
    cancelled). Closing the iterator early, or a ``KeyboardInterrupt`` while waiting,
    cancels the tasks not yet finished.
    """
    plan = executor or Executor()
    if not tasks:
        return
    if plan.scheduler is not None:
        yield from _run_on_dask(function, tasks, plan.scheduler)
    elif plan.local == "inline" or len(tasks) == 1 or plan.local_workers == 1:
        for index, task in enumerate(tasks):
            yield index, function(task)
    else:
        yield from _run_in_processes(function, tasks, min(plan.local_workers, len(tasks)))


def _run_in_processes(
    function: Callable[[T], R], tasks: Sequence[T], workers: int
) -> Iterator[tuple[int, R]]:
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))
    futures: dict[Future[R], int] = {}
    try:
        futures = {pool.submit(function, task): index for index, task in enumerate(tasks)}
        for future in as_completed(futures):
            yield futures[future], future.result()
    finally:
        for future in futures:
            future.cancel()
        pool.shutdown(wait=True, cancel_futures=True)


def _run_on_dask(
    function: Callable[[T], R], tasks: Sequence[T], scheduler: str
) -> Iterator[tuple[int, R]]:
    try:
        from distributed import Client
        from distributed import as_completed as dask_as_completed
    except ImportError as error:  # the optional extra is not installed
        raise ParameterError(
            "a Dask scheduler was given but 'distributed' is not installed "
            "(pip install 'dask[distributed]', see requirements/dev.txt)"
        ) from error
    client: Any = Client(scheduler, set_as_default=False)  # type: ignore[no-untyped-call]
    futures: dict[Any, int] = {}
    try:
        futures = {
            client.submit(function, task, pure=False): index for index, task in enumerate(tasks)
        }
        finished = dask_as_completed(list(futures), loop=client.loop)  # type: ignore[no-untyped-call]
        for future in finished:
            yield futures[future], future.result()
    finally:
        pending = [future for future in futures if not future.done()]
        if pending:
            client.cancel(pending)
        client.close()
