"""Executors: how a batch runs its per-texture jobs (in this process, or in a pool of worker processes).

An executor is ``run(fn, items, *, jobs, progress) -> list`` of results in item order;
``fn(item, threads)`` must be picklable and must never raise for bad input (jobs
return failed rows). Executors register in :data:`EXECUTORS` (docs/architecture.md,
"Adding an executor").
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor, as_completed

import numba

from fourtex.core.registry import Registry

#: name -> executor function (signature in the module docstring).
EXECUTORS: Registry = Registry("executor")


def _init_worker(threads: int) -> None:
    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))


def run_local(fn, items: list, *, jobs: int | None = None, progress=None, on_crash=None) -> list:
    """Run ``fn(item, threads)`` for every item: in this process (``jobs == 1``) or in a process pool.

    Parameters
    ----------
    fn : picklable callable
        ``fn(item, threads) -> result``; ``threads`` is each job's share of the cores.
    items : list
    jobs : int, optional
        Concurrent jobs (default: all cores), at most one per item.
    progress : callable, optional
        Called with each finished result, in completion order.
    on_crash : callable, optional
        ``on_crash(item, exc) -> result`` for an item whose worker process died (e.g.
        killed for memory); without it the exception propagates.

    Returns
    -------
    list
        One result per item, in item order.
    """
    cores = os.cpu_count() or 1
    jobs = cores if jobs is None else max(1, int(jobs))
    jobs = min(jobs, max(1, len(items)))
    threads = max(1, cores // jobs)
    results: list = [None] * len(items)
    if jobs == 1:
        for i, item in enumerate(items):
            results[i] = fn(item, threads)
            if progress:
                progress(results[i])
        return results
    # spawn, not fork: a parent that already ran a numba parallel kernel holds an
    # OpenMP runtime that must not be forked. Not forkserver either: on Python 3.11 its
    # server ignores the parent's sys.path and imports from the current folder, where
    # a source checkout's fourtex/ would shadow the installed package.
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_init_worker,
                             initargs=(threads,)) as pool:
        futures = {pool.submit(fn, item, threads): i for i, item in enumerate(items)}
        for fut in as_completed(futures):
            i = futures[fut]
            try:
                results[i] = fut.result()
            except Exception as e:  # the worker itself died
                if on_crash is None:
                    raise
                results[i] = on_crash(items[i], e)
            if progress:
                progress(results[i])
    return results


EXECUTORS.register("local", run_local)
