"""Campaigns: many independent work items (accuracy chunks, fuzz chunks, Z-width trials, sweep
runs) on local worker processes or on a Dask cluster, their results in item order.

Each item carries its own seed, so the merged result is the same for any number of workers
and on any scheduler: a worker only ever decides *where* an item runs, never what it draws.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from .recorder import stop_on_signals

Progress = Callable[[int, int], None]


class SchedulerError(RuntimeError):
    """The Dask scheduler cannot be used (the optional extra is missing, or no answer)."""


class Interrupted(KeyboardInterrupt):
    """Ctrl-C during a campaign: ``done`` holds the results of the items that finished before
    it, in item order (the leading items), the rest cancelled."""

    def __init__(self, done: list[Any]) -> None:
        super().__init__(f"interrupted after {len(done)} items")
        self.done = done


def default_workers() -> int:
    """All the cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def run(fn: Callable[[Any], Any], items: Sequence[Any], workers: int | None = None,
        scheduler: str | None = None, progress: Progress | None = None) -> list[Any]:
    """``[fn(item) for item in items]``, on ``workers`` local processes (default: every core;
    1 runs them here, in order) or, with ``scheduler`` (``tcp://host:8786``, or the address of
    any running Dask scheduler), on that cluster. ``fn`` and the items must pickle (a
    module-level function and plain data). Ctrl-C or SIGTERM raises :class:`Interrupted`
    with the results of the leading items that finished."""
    with stop_on_signals(interrupt=True):  # SIGTERM as Ctrl-C (the local workers inherit it)
        if scheduler:
            return _on_dask(fn, items, scheduler, progress)
        return _local(fn, items, workers or default_workers(), progress)


def _local(fn: Callable[[Any], Any], items: Sequence[Any], n: int,
           progress: Progress | None) -> list[Any]:
    out: list[Any] = []
    if n == 1 or len(items) <= 1:
        try:
            for i, item in enumerate(items):
                out.append(fn(item))
                if progress is not None:
                    progress(i + 1, len(items))
        except KeyboardInterrupt:
            raise Interrupted(out) from None
        return out
    pool = ProcessPoolExecutor(min(n, len(items)))
    try:
        for i, r in enumerate(pool.map(fn, items)):
            out.append(r)
            if progress is not None:
                progress(i + 1, len(items))
    except KeyboardInterrupt:
        running = list((pool._processes or {}).values())  # shutdown forgets them
        pool.shutdown(wait=False, cancel_futures=True)
        for worker in running:  # stop their items too: a SIGTERM may have reached only us
            worker.terminate()
        raise Interrupted(out) from None
    pool.shutdown()
    return out


def _on_dask(fn: Callable[[Any], Any], items: Sequence[Any], scheduler: str,
             progress: Progress | None) -> list[Any]:
    try:
        from distributed import Client, as_completed
    except ImportError as e:
        raise SchedulerError("--scheduler needs Dask distributed: pip install "
                             "'impctl[cluster]'") from e
    try:
        client = Client(scheduler, timeout=10)
    except OSError as e:
        raise SchedulerError(f"no Dask scheduler answers at {scheduler}: {e}") from e
    with client:
        futures = client.map(fn, list(items), pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        out: list[Any] = [None] * len(futures)
        for done, fut in enumerate(as_completed(futures), start=1):
            out[index[fut.key]] = fut.result()
            if progress is not None:
                progress(done, len(futures))
    return out
