"""The batch engine shared by ``fourtex preprocess`` and ``fourtex sbm``.

:func:`run_batch` takes the discovered tasks (:mod:`fourtex.batch.discover`), a job
(:mod:`fourtex.batch.job`) and a planner (:mod:`fourtex.batch.incremental`) and

1. removes the temporaries that killed runs left for these outputs (older than this run);
2. decides per task -- in this process, reading only JSON and hashes -- whether its
   output is up to date, stale or damaged; the executor's workers are started early,
   while this runs, when outputs are missing;
3. runs the jobs on the executor (:mod:`fourtex.batch.executors`), the first SIGINT or
   SIGTERM stopping it after the textures in progress (a second stops it at once);
4. turns each job's row into the report row (status, reason, attempts), checks that
   every output it claims exists here, and removes what this run's dead workers left.

Rows share one format for both commands (docs/batch.md): ``source``, ``output``,
``status`` (:data:`STATUSES`), ``reason``, ``seconds``, ``attempts``, ``error``,
``warnings`` and ``timings``, then the job's own fields.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from fourtex.batch.allocator import tune_allocator
from fourtex.batch.cleanup import remove_temporaries
from fourtex.batch.discover import Task
from fourtex.batch.executors import EXECUTORS
from fourtex.batch.incremental import Plan
from fourtex.batch.job import JOB_FIELDS
from fourtex.core.errors import FourtexError
from fourtex.io.images import image_size

#: Row statuses, in report order. ``interrupted``: never started (the run was stopped).
STATUSES = ("ok", "rebuilt", "skipped", "failed", "interrupted")
#: Threads hashing sources and outputs while planning (hashlib releases the GIL).
PLAN_THREADS = 4


@dataclass
class BatchResult:
    """Rows (in task order) and what a summary needs.

    Attributes
    ----------
    command : str
    rows : list of dict
    seconds : float
        Wall time of the whole run.
    interrupted : str or None
        The signal that stopped the run (``"SIGINT"``, ``"SIGTERM"``), or None.
    cleaned : list of str
        Temporaries of killed runs that were removed.
    """

    command: str
    rows: list
    seconds: float
    interrupted: str | None = None
    cleaned: list = field(default_factory=list)

    @property
    def counts(self) -> dict:
        return {s: sum(1 for r in self.rows if r["status"] == s) for s in STATUSES}

    @property
    def written(self) -> int:
        """Outputs written by this run (``ok`` and ``rebuilt``)."""
        c = self.counts
        return c["ok"] + c["rebuilt"]

    @property
    def failed(self) -> int:
        return self.counts["failed"]


class Stop:
    """Stop flags set by signals: ``stop`` after the current textures; a second signal sets
    ``hard`` and raises KeyboardInterrupt, which abandons the textures in progress."""

    def __init__(self):
        self.stop = threading.Event()
        self.hard = threading.Event()
        self.signal: str | None = None

    def __call__(self, signum, frame):
        if self.stop.is_set():
            self.hard.set()
            raise KeyboardInterrupt
        self.signal = signal.Signals(signum).name
        self.stop.set()


@contextmanager
def stop_on_signals(flags: Stop | None = None):
    """Catch SIGINT and SIGTERM for the block (main thread only) into a `Stop` (yielded)."""
    flags = flags if flags is not None else Stop()
    if threading.current_thread() is not threading.main_thread():
        yield flags
        return
    old = {s: signal.signal(s, flags) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield flags
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def base_row(task: Task, plan: Plan) -> dict:
    return {"source": task.source, "output": task.output, "status": plan.status, "reason": plan.reason,
            "seconds": 0.0, "attempts": 0, "error": None, "warnings": [], "timings": {}}


def _final_row(task: Task, plan: Plan, row: dict, attempts: int, fields=()) -> dict:
    out = {**base_row(task, plan), **dict.fromkeys(fields)}
    out.update({k: v for k, v in row.items() if k not in ("source", "output", "status", "reason")})
    out["attempts"] = attempts
    if row.get("status") != "ok":
        out["status"] = "failed"
        out["error"] = out.get("error") or f"{task.source}: failed"
    elif not Path(task.output).exists():
        # the job says it wrote the output, but this machine cannot see it (no shared file system?)
        out["status"] = "failed"
        out["error"] = (f"{task.source}: the worker wrote {task.output}, but it is not there on this machine "
                        f"(executor workers must share the output folder)")
    return out


def crashed_row(task: Task, message: str) -> dict:
    """The job row of a texture whose worker died (or whose job raised)."""
    return {"status": "failed", "error": f"{task.source}: {message}"}


# long: eleven parameters, the batch options every command passes through unchanged (cli/batching.py)
def run_batch(command: str, tasks: list[Task], job, plan, *, force: bool = False, executor: str = "local",
              jobs: int | None = None, scheduler: str | None = None, out_dir=None, progress=None,
              executor_options: dict | None = None) -> BatchResult:
    """Run one batch (see the module docstring).

    Parameters
    ----------
    command : str
        ``"preprocess"`` or ``"sbm"`` (for the report).
    tasks : list of Task
    job : Job
        The per-texture job.
    plan : callable
        ``plan(task, force=...) -> Plan`` (:mod:`fourtex.batch.incremental`).
    force : bool
        Rebuild up-to-date outputs too.
    executor, jobs, scheduler
        The executor's name in :data:`EXECUTORS` and its options.
    out_dir : path, optional
        The output folder (the Dask executor checks its workers can see it).
    progress : callable, optional
        ``progress(row)`` for every final row, in completion order.
    executor_options : dict, optional
        Options only that executor takes, passed to its factory (``dask``:
        ``connect_timeout``); an executor refuses those it does not know (TypeError).

    Returns
    -------
    BatchResult
    """
    t0 = time.perf_counter()
    started = time.time()
    tune_allocator()  # before the job threads start: they share one arena (fourtex.batch.allocator)
    fields = JOB_FIELDS.get(getattr(job, "name", None), ())
    outputs = [t.output for t in tasks]
    cleaned = [str(p) for p in remove_temporaries(outputs, older_than=started)]
    ex = EXECUTORS.get(executor)(jobs=jobs, scheduler=scheduler, **(executor_options or {}))
    rows: list = [None] * len(tasks)
    plans: list = []
    flags = Stop()
    try:
        with stop_on_signals(flags):
            missing = sum(not Path(o).exists() for o in outputs)
            if missing >= 2:  # certainly work to do: let the workers start while we check the rest
                ex.start(len(tasks), out_dir, tasks[0].source)
            with ThreadPoolExecutor(PLAN_THREADS) as pool:
                plans = list(pool.map(lambda t: _plan(plan, t, force), tasks))
                todo = []
                for i, (t, p) in enumerate(zip(tasks, plans, strict=True)):
                    if p.todo:
                        todo.append(i)
                    else:
                        rows[i] = {**base_row(t, p), **dict.fromkeys(fields), **p.info}
                        if progress:
                            progress(rows[i])
                if len(todo) > 1 and getattr(ex, "workers_for", lambda n: n)(len(todo)) > 1:
                    todo = largest_first(todo, [tasks[i].source for i in todo], pool)

            def done(k, row, attempts):
                i = todo[k]
                rows[i] = _final_row(tasks[i], plans[i], row, attempts, fields)
                if progress:
                    progress(rows[i])

            if todo and not flags.stop.is_set():
                ex.start(len(todo), out_dir, tasks[todo[0]].source)
                ex.run(job, [tasks[i] for i in todo], progress=done, on_crash=crashed_row,
                       stop=flags.stop, hard_stop=flags.hard)
    except KeyboardInterrupt:  # a second signal: abandon the textures in progress
        if not flags.hard.is_set():
            raise
        ex.close(kill=True)
    finally:
        ex.close()
        remove_temporaries(outputs, newer_than=started)  # what this run's killed workers left
    for i, t in enumerate(tasks):
        if rows[i] is None:
            rows[i] = {**base_row(t, plans[i] if plans else Plan(True, "ok", "")), **dict.fromkeys(fields),
                       "status": "interrupted", "reason": "the run was stopped before this texture started"}
    return BatchResult(command, rows, time.perf_counter() - t0, flags.signal, cleaned)


def largest_first(items: list, sources: list, pool) -> list:
    """``items`` in the order to start them: the largest source first (texels x channels from its header).

    Several jobs at once finish together only if the longest start first (the longest
    processing time rule): in name order a large texture drawn last ran alone while the
    other cores idled (8 photographs, retina 1411x1411 among 512x512 ones). Ties, and
    sources whose header cannot be read (their size on disk is used; they fail quickly),
    keep their order. About 0.3 ms a header, read on ``pool``'s threads. The local and process
    executors reorder only with more than one job; Dask always (its workers are many).
    """
    weights = list(pool.map(_weight, sources))
    order = sorted(range(len(items)), key=lambda k: -weights[k])  # stable: ties keep their order
    return [items[k] for k in order]


def _weight(source) -> int:
    try:
        w, h, c = image_size(source, max_pixels=1 << 62)  # any size: the job applies --max-pixels
        return w * h * max(1, c)
    except (FourtexError, OSError, ValueError):
        try:
            return os.stat(source).st_size
        except (OSError, ValueError):
            return 0


def _plan(plan, task: Task, force: bool) -> Plan:
    """``plan(task)``; an output that cannot even be checked is rebuilt (the job reports any real problem)."""
    try:
        return plan(task, force=force)
    except OSError as e:
        return Plan(True, "ok", f"could not check the old output ({e.strerror or e})")
