"""Campaigns: many independent work items (accuracy chunks, fuzz chunks, Z-width trials, sweep
runs) on local worker processes or on a Dask cluster, their results in item order.

Each item carries its own seed, so the merged result is the same for any number of workers
and on any scheduler: a worker only ever decides *where* an item runs, never what it draws.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from ..bus.recorder import held, stop_on_signals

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
    with stop_on_signals(interrupt=True) as stop:  # SIGTERM as Ctrl-C
        if scheduler:
            return _on_dask(fn, items, scheduler, progress)
        return _local(fn, items, workers or default_workers(), progress, stop)


def _worker_signals() -> None:
    """A local worker leaves stopping to the campaign: it ignores Ctrl-C and ends at SIGTERM at
    once (it inherits the campaign's handlers), so that the campaign stops it with itself."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _local(fn: Callable[[Any], Any], items: Sequence[Any], n: int,
           progress: Progress | None, stop: dict) -> list[Any]:
    out: list[Any] = []
    pool = None
    try:
        if n == 1 or len(items) <= 1:
            results = map(fn, items)
        else:
            pool = ProcessPoolExecutor(min(n, len(items)), initializer=_worker_signals)
            with held(stop):  # the workers fork at the first item: each known to the pool
                results = pool.map(fn, items)
        for r in results:
            out.append(r)
            if progress is not None:
                progress(len(out), len(items))
            if stop["signal"] is not None:  # its KeyboardInterrupt was lost, raised where
                raise KeyboardInterrupt(stop["signal"])  # Python ignores exceptions
    except (KeyboardInterrupt, BrokenProcessPool) as e:
        if isinstance(e, BrokenProcessPool) and stop["signal"] is None:
            raise  # a worker died of itself (a SIGTERM to the group may end them first)
        if pool is not None:
            running = list((pool._processes or {}).values())  # shutdown forgets them
            pool.shutdown(wait=False, cancel_futures=True)
            for worker in running:  # their items too
                worker.terminate()
        raise Interrupted(out) from None
    if pool is not None:
        pool.shutdown()
    return out


SCHEDULER_TIMEOUT_S = 10
"""Seconds to wait for a Dask scheduler to answer before naming it in the error."""


def _on_dask(fn: Callable[[Any], Any], items: Sequence[Any], scheduler: str,
             progress: Progress | None) -> list[Any]:
    try:
        from distributed import Client, as_completed
    except ImportError as e:
        raise SchedulerError("--scheduler needs Dask distributed: pip install "
                             "'impctl[cluster]'") from e
    try:
        client = Client(scheduler, timeout=SCHEDULER_TIMEOUT_S)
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
