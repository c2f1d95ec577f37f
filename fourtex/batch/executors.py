"""Executors: where a batch runs its per-texture jobs.

An executor is a class registered in :data:`EXECUTORS`, built as
``factory(jobs=None, scheduler=None)``, with

- ``start(count, out_dir=None, source=None)``: get ready for about ``count`` textures
  writing under ``out_dir`` (spawn workers, connect, check the workers can see the
  output folder and the ``source`` of one texture); may be called early, while the
  parent still checks which outputs are up to date, and more than once;
- ``run(job, items, *, progress, on_crash, stop, hard_stop) -> list``: ``(row,
  attempts)`` per item in item order, None for items never started (interrupted).
  ``job(item, threads) -> row`` is a picklable :class:`fourtex.batch.job.Job`;
  ``progress(index, row, attempts)`` is called in the parent as each finishes;
  ``on_crash(item, message) -> row`` builds the failed row of a texture whose worker
  died too often; ``stop`` / ``hard_stop`` are events (finish the running textures /
  stop now);
- ``close(kill=False)``: release the workers (``kill``: at once, abandoning textures in
  progress).

``local`` (the default) runs jobs in this process (one job) or in a pool of spawned
worker processes (:mod:`fourtex.batch.pool`); ``dask`` runs one task per texture on a
Dask cluster (:mod:`fourtex.batch.dask_executor`, optional extra ``fourtex[dask]``,
registered lazily). See docs/batch.md.
"""

from __future__ import annotations

import os

from fourtex.batch.pool import ProcessPool
from fourtex.core.errors import FourtexError
from fourtex.core.registry import Registry

#: name -> executor class (interface in the module docstring).
EXECUTORS: Registry = Registry("executor")


class ExecutorUnavailable(FourtexError):
    """An executor cannot start (unreachable cluster, workers that cannot see the files): no work was done."""


def cores() -> int:
    """Cores this process may use (its CPU affinity where the platform tells it)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except (AttributeError, OSError):
        return os.cpu_count() or 1


class LocalExecutor:
    """Jobs on this machine: in this process for one job at a time, else in worker processes.

    Parameters
    ----------
    jobs : int, optional
        Concurrent jobs (default: all cores), at most one per texture. Each job gets an
        equal share of the cores as threads.
    scheduler : None
        Not used (a usage error if given).
    """

    name = "local"

    def __init__(self, *, jobs: int | None = None, scheduler: str | None = None):
        if scheduler is not None:
            raise ValueError("--scheduler is for --executor dask")
        self.jobs = cores() if jobs is None else max(1, int(jobs))
        self._pool: ProcessPool | None = None

    def workers_for(self, count: int) -> int:
        return max(1, min(self.jobs, count))

    def start(self, count: int, out_dir=None, source: str | None = None) -> None:
        workers = self.workers_for(count)
        if workers > 1 and self._pool is None:
            self._pool = ProcessPool(workers, max(1, cores() // workers))
            self._pool.start()

    def run(self, job, items: list, *, progress=None, on_crash=None, stop=None, hard_stop=None) -> list:
        if not items:
            return []
        self.start(len(items))
        if self._pool is not None:
            return self._pool.run(job, items, progress=progress, on_crash=on_crash, stop=stop, hard_stop=hard_stop)
        results: list = [None] * len(items)
        threads = cores()
        for i, item in enumerate(items):
            if stop is not None and stop.is_set():
                break
            try:
                row = job(item, threads)
            except Exception as e:  # noqa: BLE001 - a job must never raise; report the bug instead
                row = on_crash(item, f"job raised {type(e).__name__}: {e}")
            results[i] = (row, 1)
            if progress:
                progress(i, row, 1)
        return results

    def close(self, kill: bool = False) -> None:
        if self._pool is not None:
            self._pool.close(kill=kill)
            self._pool = None


EXECUTORS.register("local", LocalExecutor)
EXECUTORS.register_lazy("dask", "fourtex.batch.dask_executor:DaskExecutor",
                        hint="install the extra: pip install 'fourtex[dask]'")


def run_local(fn, items: list, *, jobs: int | None = None, progress=None, on_crash=None) -> list:
    """Run ``fn(item, threads)`` for every item with the local executor; results in item order.

    ``progress(result)`` is called as each finishes; ``on_crash(item, message)`` gives the
    result of an item whose worker died twice (default: an exception is raised).
    """
    def crash(item, message):
        if on_crash is None:
            raise RuntimeError(message)
        return on_crash(item, message)

    ex = LocalExecutor(jobs=jobs)
    try:
        out = ex.run(fn, list(items), progress=(lambda i, r, a: progress(r)) if progress else None,
                     on_crash=crash)
    finally:
        ex.close()
    return [r for r, _ in out]
