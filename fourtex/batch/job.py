"""A batch job by name: the per-texture function every executor runs, resolved where it runs.

:data:`JOBS` maps a name to ``fn(task, threads, **options) -> row``. The entries are
registered lazily (``"module:attribute"``), so the batch's parent process -- which only
discovers, checks, schedules and reports -- never imports the pre-processing stack;
each worker imports the job's module when it runs its first texture.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from fourtex.core.registry import Registry

#: name -> ``fn(task, threads, **options) -> row`` (see :mod:`fourtex.batch.preprocess_job`, :mod:`fourtex.batch.jobs`).
JOBS: Registry = Registry("batch job")
JOBS.register_lazy("preprocess", "fourtex.batch.preprocess_job:preprocess_task")
JOBS.register_lazy("sbm", "fourtex.batch.jobs:sbm_task")

#: The fields a job adds to the report rows (None where a row has no value: a skipped,
#: failed or interrupted texture), so that every row of a report has the same keys.
JOB_FIELDS = {
    "preprocess": ("width", "height", "channels", "memory_multiple", "normal_map"),
    "sbm": ("kind", "width", "height", "levels", "k", "replaced_normals", "sha256", "text_output", "level_stats"),
}


@dataclass(frozen=True)
class Job:
    """A job name and its options: a small, picklable callable ``job(task, threads) -> row``.

    Attributes
    ----------
    name : str
        A :data:`JOBS` entry.
    options : dict
        Plain keyword options (parameters as dicts), the same for every texture.
    """

    name: str
    options: dict = field(default_factory=dict)

    def __call__(self, task, threads: int) -> dict:
        return JOBS.get(self.name)(task, threads, **self.options)
