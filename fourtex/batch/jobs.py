"""The ``sbm`` batch job: one normal or height map into an SBM file (and the SBM file of a normal-map bundle).

:func:`sbm_job` is a pure function of plain picklable values that returns one report row
and never raises for bad input, so any executor (:mod:`fourtex.batch.executors`) can run
it; :func:`sbm_task` is its :data:`fourtex.batch.job.JOBS` entry. The ``preprocess`` job
lives in :mod:`fourtex.batch.preprocess_job` (re-exported here), which imports none of
this module's numba stack.
"""

from __future__ import annotations

import os
import time
import traceback
from pathlib import Path

import numba

from fourtex import __version__
from fourtex.batch.discover import Task
from fourtex.batch.incremental import sbm_header_params, sbm_job_params
from fourtex.batch.preprocess_job import preprocess_job, preprocess_task, threads_for_job, warnings_into
from fourtex.bump.normals import load_normal_input, plausibility_warning
from fourtex.bump.sbm import sbm_pyramid
from fourtex.core.errors import FourtexError, show_path
from fourtex.core.params import SBMJobParams
from fourtex.formats.sbmfile import write_sbm, write_sbm_text

__all__ = ["JOB_DEFAULTS", "preprocess_job", "preprocess_task", "sbm_file", "sbm_job", "sbm_task", "threads_for_job"]

#: Defaults of the `sbm_job` parameters (also the CLI defaults).
JOB_DEFAULTS = sbm_job_params()


def sbm_job(path, out_path, params: dict | None = None) -> dict:
    """Pre-process one normal or height map file into an SBM file (the unit of `fourtex sbm`).

    Parameters
    ----------
    path : str or Path
        The input image.
    out_path : str or Path
        The ``.sbm`` file to write (atomically; its folder is created). With
        ``params["text"]`` the text export goes to ``out_path + ".txt"``.
    params : dict, optional
        Any of `JOB_DEFAULTS`: ``vectors`` ("auto" or int), ``seed``, ``max_cycles``,
        ``max_samples``, ``learn_from``, ``input`` ("auto" | "height" | "normal"), ``height_scale``,
        ``text`` (bool).

    Returns
    -------
    dict
        A report row: ``input``, ``output``, ``status`` ("ok" or "failed"), ``seconds``,
        ``error`` (None or the message), ``warnings`` (list of text), and when ok
        ``kind``, ``width``, ``height``, ``levels``, ``k`` (slots per level),
        ``replaced_normals``, ``sha256``, ``text_output`` and ``level_stats``. Bad input
        (a `FourtexError`) and write errors give a failed row; programming errors
        propagate.
    """
    t0 = time.perf_counter()
    p = sbm_job_params(params)
    row = {"input": str(path), "output": str(out_path), "status": "failed", "seconds": 0.0, "error": None,
           "warnings": [], "timings": {}}
    timings = row["timings"]  # seconds per stage, as preprocess rows have them (read, learn, write)
    writing = str(path)
    try:
        src = load_normal_input(path, input=p["input"], height_scale=p["height_scale"])
        timings["read"] = time.perf_counter() - t0
        learn = SBMJobParams.from_dict(p).learning()
        t_learn = time.perf_counter()
        result = sbm_pyramid(src.normals, params=learn)
        timings["learn"] = time.perf_counter() - t_learn
        meta = {
            "fourtex_version": __version__,
            "source": {"name": os.path.basename(str(path)), "sha256": src.sha256, "kind": src.kind,
                       "channels": src.channels, "format": src.source_format,
                       "replaced_normals": src.n_replaced},
            "params": sbm_header_params(p, src.kind),
            "learning": [{k: s[k] for k in ("level", "cycles_mean", "cycles_max", "capped")}
                         for s in result.stats],
        }
        writing = str(out_path)
        t_write = time.perf_counter()
        write_sbm(out_path, result.levels, meta)
        text_out = None
        if p["text"]:
            text_out = writing = str(out_path) + ".txt"  # a failure now is the export's, not the .sbm's
            write_sbm_text(text_out, result.levels, meta)
        timings["write"] = time.perf_counter() - t_write
    except FourtexError as e:
        row["error"] = str(e)
    except OSError as e:
        row["error"] = f"{show_path(writing)}: cannot write ({e.strerror or e})"
    else:
        h, w = src.normals.shape[:2]
        if src.n_replaced:
            row["warnings"].append(f"{path}: {src.n_replaced} zero or non-finite normals replaced by (0, 0, 1)")
        if p["input"] == "auto":
            warning = plausibility_warning(src.stats, str(path))
            if warning:
                row["warnings"].append(warning)
        row.update({"status": "ok", "kind": src.kind, "width": w, "height": h, "levels": len(result.levels),
                    "k": [lv.k for lv in result.levels], "replaced_normals": src.n_replaced,
                    "sha256": src.sha256, "text_output": text_out,
                    "level_stats": result.stats})
    row["seconds"] = time.perf_counter() - t0
    return row


def sbm_task(task: Task, threads: int, *, params: dict) -> dict:
    """The ``sbm`` batch job: :func:`sbm_job` with ``threads`` threads; never raises.

    A stale text export (``<output>.txt`` of an older SBM file) is removed when the SBM
    file is rewritten without ``text``.
    """
    caught: list = []
    with threads_for_job(threads, numba=numba), warnings_into(caught, task.source):
        try:
            row = sbm_job(task.source, task.output, params)
        except Exception as e:  # noqa: BLE001 - keep going: one bad file must not stop the batch
            return {"status": "failed", "error": f"{task.source}: internal error {type(e).__name__}: {e}\n"
                                                 f"{traceback.format_exc()}"}
    row["warnings"] = [w for w in row.get("warnings") or [] if w not in caught] + caught
    row.pop("input", None)
    text = Path(task.output + ".txt")
    if row["status"] == "ok" and not sbm_job_params(params)["text"] and text.is_file():
        text.unlink()
    return row


def sbm_file(source, path, params: dict, threads: int | None = None) -> dict:
    """The SBM file of a normal-map bundle: :func:`sbm_job` with numba limited to ``threads`` threads (this
    thread's setting)."""
    if not threads:
        return sbm_job(source, path, params)
    before = numba.get_num_threads()
    numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    try:
        return sbm_job(source, path, params)
    finally:
        numba.set_num_threads(before)
