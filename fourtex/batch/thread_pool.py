"""The local executor's threads: several textures at once in this process, with no worker start-up.

Pre-processing spends its time in code that releases the GIL -- scipy.fft (given its
``workers``), numpy's whole-array loops and sorts, OpenImageIO's reads, writes and
compression, SHA-256 -- so two textures on two threads keep two cores busy, and the
process pays its imports (0.3-0.5 s of CPU: numpy, scipy.fft, OpenImageIO) once instead
of once per worker process. Measured on 32 and 8 textures in docs/performance.md
("Batch throughput (issue 21)").

A job that raises fails its texture alone (``on_crash``), as in a worker process. What
threads cannot give is isolation: a texture that brings the interpreter down (a crash in
a C library, the out-of-memory killer) ends the whole run, where the process pool
(:mod:`fourtex.batch.pool`, ``--executor processes``) would retry it on a fresh worker
and go on. Every output is still written atomically, so such a run leaves complete
bundles and temporaries (removed by the next run), never a partial bundle.

Rows arrive in the calling thread, which alone calls ``progress`` and waits in short
slices so that signals (the batch's SIGINT and SIGTERM handlers) are seen at once. The
threads are daemons: a second signal abandons the textures in progress, as it kills
worker processes.
"""

from __future__ import annotations

import queue
import threading
import traceback

#: Seconds between looks at the stop flags while waiting for rows.
POLL = 0.2


class ThreadPool:
    """``workers`` threads of this process, each running jobs with ``threads`` threads.

    Parameters
    ----------
    workers : int
        Jobs at once.
    threads : int
        Threads per job (the cores divided among the jobs).
    """

    def __init__(self, workers: int, threads: int):
        self.size = max(1, int(workers))
        self.threads = max(1, int(threads))

    def run(self, job, items: list, *, progress=None, on_crash=None, stop=None, hard_stop=None) -> list:
        """Run ``job(item, threads)`` for every item (the contract of :class:`fourtex.batch.pool.ProcessPool`).

        Returns
        -------
        list
            ``(result, 1)`` per item, in item order; None for items never started.
        """
        n = len(items)
        results: list = [None] * n
        done: queue.Queue = queue.Queue()
        lock = threading.Lock()
        nxt = [0]

        def take():
            with lock:
                if (stop is not None and stop.is_set()) or nxt[0] >= n:
                    return None
                nxt[0] += 1
                return nxt[0] - 1

        def work():
            while (i := take()) is not None:
                try:
                    done.put((i, job(items[i], self.threads), None))
                except BaseException as e:  # noqa: BLE001 - a job must never raise; report the bug instead
                    done.put((i, None, f"{type(e).__name__}: {e}\n{traceback.format_exc()}"))

        pool = [threading.Thread(target=work, name=f"fourtex-batch-{k}", daemon=True) for k in range(min(self.size, n))]
        for t in pool:
            t.start()
        finished = 0
        while True:
            if hard_stop is not None and hard_stop.is_set():
                break  # abandon the textures in progress (daemon threads; outputs are atomic)
            try:
                i, row, error = done.get(timeout=POLL)
            except queue.Empty:
                with lock:
                    started = nxt[0]
                if finished == started and not any(t.is_alive() for t in pool):
                    break  # every started item reported, nothing more will start
                continue
            if error is not None:
                row = on_crash(items[i], f"job raised {error}")
            results[i] = (row, 1)
            finished += 1
            if progress:
                progress(i, row, 1)
        return results
