"""Executors: where a batch runs its per-texture jobs.

An executor is a class registered in :data:`EXECUTORS`, built as
``factory(jobs=None, scheduler=None, **options)`` (``options``: what only that executor
takes, such as the Dask executor's ``connect_timeout``), with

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

``local`` (the default) runs jobs on threads of this process (:mod:`fourtex.batch.thread_pool`:
no worker start-up, one import of the pre-processing stack); ``processes`` in a pool of
spawned worker processes (:mod:`fourtex.batch.pool`: each texture isolated, a worker that
dies replaced and its texture retried once); ``dask`` runs tasks on a Dask cluster
(:mod:`fourtex.batch.dask_executor`, optional extra ``fourtex[dask]``, registered lazily).
See docs/batch.md.
"""

from __future__ import annotations

import os

from fourtex.batch.pool import ProcessPool
from fourtex.batch.thread_pool import ThreadPool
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
    """Jobs on this machine, on threads of this process (one job at a time: in the calling thread).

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

    def workers_for(self, count: int) -> int:
        return max(1, min(self.jobs, count))

    def start(self, count: int, out_dir=None, source: str | None = None) -> None:
        """Nothing to start: the threads are made per run."""

    def run(self, job, items: list, *, progress=None, on_crash=None, stop=None, hard_stop=None) -> list:
        if not items:
            return []
        workers = self.workers_for(len(items))
        if workers > 1:
            return ThreadPool(workers, max(1, cores() // workers)).run(
                job, items, progress=progress, on_crash=on_crash, stop=stop, hard_stop=hard_stop)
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
        """Nothing to release (abandoned threads, after a second signal, are daemons)."""


class ProcessExecutor:
    """Jobs in spawned worker processes of this machine, one texture per worker at a time.

    For isolation: a worker killed mid-texture (the out-of-memory killer) is replaced and its
    texture retried once on a fresh worker; a second death fails that texture alone.

    Parameters
    ----------
    jobs : int, optional
        Worker processes (default: all cores), at most one per texture. Each job gets an
        equal share of the cores as threads.
    scheduler : None
        Not used (a usage error if given).
    """

    name = "processes"

    def __init__(self, *, jobs: int | None = None, scheduler: str | None = None):
        if scheduler is not None:
            raise ValueError("--scheduler is for --executor dask")
        self.jobs = cores() if jobs is None else max(1, int(jobs))
        self._pool: ProcessPool | None = None

    def workers_for(self, count: int) -> int:
        return max(1, min(self.jobs, count))

    def start(self, count: int, out_dir=None, source: str | None = None) -> None:
        """Spawn the workers now, so that they import while the parent checks outputs."""
        if self._pool is None:
            workers = self.workers_for(count)
            self._pool = ProcessPool(workers, max(1, cores() // workers))
            self._pool.start()

    def run(self, job, items: list, *, progress=None, on_crash=None, stop=None, hard_stop=None) -> list:
        if not items:
            return []
        self.start(len(items))
        return self._pool.run(job, items, progress=progress, on_crash=on_crash, stop=stop, hard_stop=hard_stop)

    def close(self, kill: bool = False) -> None:
        if self._pool is not None:
            self._pool.close(kill=kill)
            self._pool = None


EXECUTORS.register("local", LocalExecutor)
EXECUTORS.register("processes", ProcessExecutor)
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
