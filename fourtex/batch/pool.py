"""The local executor's worker processes: one texture at a time each, a dead one replaced.

Each worker is a spawned process with a pipe to the parent. The parent hands a worker
one texture, waits on every busy worker's pipe and process sentinel at once, and so
always knows which texture a worker held when it died. A worker that dies (killed for
memory, ``kill -9``) is replaced by a fresh process and its texture is retried once, on a
fresh worker; a second death fails that texture alone and the batch goes on. (A
``concurrent.futures`` pool cannot do this: one death breaks the whole pool and fails
every texture in flight.)

Workers ignore SIGINT -- Ctrl-C on a terminal reaches the whole process group, and the
parent decides -- and die with the parent (:mod:`fourtex.batch.lifecycle`). The pool is
started from the main thread, which ``PR_SET_PDEATHSIG`` ties the workers' lives to.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import traceback
from collections import deque
from multiprocessing.connection import wait

from fourtex.batch.allocator import tune_allocator
from fourtex.batch.lifecycle import die_with_parent
from fourtex.core.errors import FourtexError

#: Seconds between looks at the stop flags while waiting for workers.
POLL = 0.2


def _worker_main(conn, parent_pid: int, threads: int) -> None:
    """A worker's loop: receive ``(index, job, item)``, send ``("done", index, row)``."""
    die_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    tune_allocator()
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return  # the parent is gone
        if msg is None:
            return
        index, job, item = msg
        try:
            reply = ("done", index, job(item, threads))
        except BaseException as e:  # noqa: BLE001 - a job must never raise; report the bug instead
            reply = ("error", index, f"{type(e).__name__}: {e}\n{traceback.format_exc()}")
        try:
            conn.send(reply)
        except (OSError, ValueError):
            return


class _Worker:
    def __init__(self, ctx, parent_pid: int, threads: int):
        self.conn, child = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(target=_worker_main, args=(child, parent_pid, threads),
                                name="fourtex-batch-worker", daemon=True)
        self.proc.start()
        child.close()
        self.index: int | None = None
        self.ran = 0

    def describe_death(self) -> str:
        code = self.proc.exitcode
        if code is not None and code < 0:
            try:
                name = signal.Signals(-code).name
            except ValueError:
                name = f"signal {-code}"
            hint = "; killed for memory?" if -code == signal.SIGKILL else ""
            return f"killed by {name}{hint}"
        return f"exited with status {code}"


class ProcessPool:
    """``workers`` spawned processes, each running jobs with ``threads`` threads.

    Parameters
    ----------
    workers : int
    threads : int
        Threads per job (the cores divided among the workers).
    retries : int
        Times a texture is retried after its worker died (default 1).
    """

    def __init__(self, workers: int, threads: int, *, retries: int = 1):
        self.size = max(1, int(workers))
        self.threads = max(1, int(threads))
        self.retries = retries
        # spawn, not fork: a parent that already ran a numba parallel kernel holds an
        # OpenMP runtime that must not be forked. Not forkserver either: on Python 3.11 its
        # server ignores the parent's sys.path and imports from the current folder, where
        # a source checkout's fourtex/ would shadow the installed package.
        self._ctx = multiprocessing.get_context("spawn")
        self._workers: list[_Worker] = []
        self._spawned = 0

    @property
    def pids(self) -> list[int]:
        return [w.proc.pid for w in self._workers]

    def start(self) -> None:
        """Spawn the workers now (they import while the parent does other work)."""
        while len(self._workers) < self.size:
            self._spawn()

    def _spawn(self) -> _Worker:
        w = _Worker(self._ctx, os.getpid(), self.threads)
        self._workers.append(w)
        self._spawned += 1
        return w

    # long: one loop over the worker protocol (dispatch, results, crashes, stop, hard stop) that reads
    # top to bottom; split, its shared state would travel through five helpers.
    def run(self, job, items: list, *, progress=None, on_crash=None, stop=None, hard_stop=None) -> list:
        """Run ``job(item, threads)`` for every item.

        Parameters
        ----------
        job : picklable callable
            Must not raise for bad input (a raised exception becomes ``on_crash``).
        items : list
        progress : callable, optional
            ``progress(index, result, attempts)`` as each item finishes.
        on_crash : callable
            ``on_crash(item, message) -> result`` for an item whose job raised, or whose
            worker died more often than ``retries`` allows.
        stop, hard_stop : threading.Event, optional
            ``stop``: start no further item, finish the running ones. ``hard_stop``: kill
            the workers now.

        Returns
        -------
        list
            ``(result, attempts)`` per item, in item order; None for items never started.
        """
        self.start()
        n = len(items)
        results: list = [None] * n
        attempts = [0] * n
        queue = deque(range(n))
        retry: deque = deque()
        max_spawns = self._spawned + 2 * n + self.size + 4  # no endless respawning of a broken environment

        def finish(i, value):
            results[i] = (value, attempts[i])
            if progress:
                progress(i, value, attempts[i])

        while True:
            if stop is not None and stop.is_set():
                queue.clear()
                retry.clear()
            if hard_stop is not None and hard_stop.is_set():
                self.close(kill=True)
                break
            for w in list(self._workers):
                if w.index is not None:
                    continue
                if not w.proc.is_alive():  # died between textures: replace it, nothing to retry
                    self._workers.remove(w)
                    w.conn.close()
                    if self._spawned >= max_spawns:
                        raise FourtexError(f"worker processes keep dying ({w.describe_death()})")
                    w = self._spawn()
                if retry and w.ran == 0:
                    i = retry.popleft()  # a texture whose worker died runs again on a fresh one
                elif queue:
                    i = queue.popleft()
                else:
                    continue
                attempts[i] += 1
                w.index, w.ran = i, w.ran + 1
                try:
                    w.conn.send((i, job, items[i]))
                except (OSError, ValueError):
                    pass  # died already: its sentinel tells below
            busy = [w for w in self._workers if w.index is not None]
            if not busy:
                if not queue and not retry:
                    break
                if retry and not any(w.ran == 0 for w in self._workers):
                    self._spawn()
                continue
            ready = set(wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], timeout=POLL))
            for w in busy:
                if w.conn in ready or w.proc.sentinel in ready:
                    msg = None
                    try:
                        if w.conn.poll():
                            msg = w.conn.recv()
                    except (EOFError, OSError):
                        msg = None
                    if msg is not None:
                        kind, i, value = msg
                        w.index = None
                        finish(i, value if kind == "done" else on_crash(items[i], f"job raised {value}"))
                        continue
                    if w.proc.is_alive():
                        continue
                    w.proc.join()
                    i, why = w.index, w.describe_death()
                    self._workers.remove(w)
                    w.conn.close()
                    stopping = stop is not None and stop.is_set()
                    if attempts[i] <= self.retries and not stopping:
                        retry.append(i)
                    elif stopping:
                        pass  # interrupted: the texture is reported as not done
                    else:
                        finish(i, on_crash(items[i], f"worker process died {attempts[i]} times while "
                                                     f"processing it (last {why})"))
                    if (queue or retry) and not stopping:
                        if self._spawned >= max_spawns:
                            raise FourtexError(f"worker processes keep dying ({why})")
                        self._spawn()
        return results

    def close(self, *, kill: bool = False) -> None:
        """Stop the workers: ask idle ones to exit (or kill all with ``kill``), then reap them."""
        for w in self._workers:
            if kill:
                w.proc.kill()
            else:
                try:
                    w.conn.send(None)
                except (OSError, ValueError):
                    pass
        for w in self._workers:
            w.proc.join(timeout=None if kill else 10)
            if w.proc.is_alive():
                w.proc.kill()
                w.proc.join()
            w.conn.close()
        self._workers = []
