"""Row-parallel kernel calls: numba kernels that release the GIL, run on all cores by threads.

Every pixel of a filter is independent, so splitting the rows into contiguous
blocks gives the same numbers as one call (each row is computed by the same
code, in the same order) in a fraction of the time.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numba

#: Below this many rows one call is cheaper than starting threads.
MIN_PARALLEL_ROWS = 8192

_POOL: ThreadPoolExecutor | None = None


def _pool(workers: int) -> ThreadPoolExecutor:
    global _POOL
    if _POOL is None or _POOL._max_workers != workers:  # noqa: SLF001
        _POOL = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="fourtex-filter")
    return _POOL


def for_row_blocks(run, n: int, *, workers: int | None = None) -> None:
    """Call ``run(start, stop)`` over ``[0, n)`` in contiguous blocks on worker threads.

    Eight blocks per worker, taken as threads free up: the cost of a pixel varies by
    orders of magnitude (grazing footprints sit together near the horizon), so equal
    halves would leave one core idle. ``run`` must only write rows ``start:stop`` of
    its outputs and call a ``nogil`` kernel; exceptions propagate. ``workers`` defaults
    to ``numba.get_num_threads()`` (all cores unless ``NUMBA_NUM_THREADS`` or
    ``numba.set_num_threads`` says otherwise), so one setting limits these threads
    and the ``parallel=True`` kernels alike.
    """
    workers = workers or numba.get_num_threads() or os.cpu_count() or 1
    if workers <= 1 or n < MIN_PARALLEL_ROWS:
        run(0, n)
        return
    blocks = 8 * workers
    edges = [n * i // blocks for i in range(blocks + 1)]
    futures = [_pool(workers).submit(run, a, b) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]
    for f in futures:
        f.result()
