"""The per-texture jobs of a batch: pre-process one texture into a bundle, or one normal map into an SBM file.

Each job is a pure function of plain picklable values (a task and parameters) that
returns one report row and never raises for bad input, so any executor
(:mod:`fourtex.batch.executors`) can run it. A failing texture returns a ``failed``
row; it never stops the others. Whether a job runs at all (its output may be up to
date) is decided before, by :mod:`fourtex.batch.incremental`; the batch entry points
:func:`preprocess_task` and :func:`sbm_task` are the :data:`fourtex.batch.job.JOBS`.
"""

from __future__ import annotations

import os
import time
import traceback
from contextlib import contextmanager
from pathlib import Path

import numba
import OpenImageIO as oiio

from fourtex import __version__
from fourtex.batch.discover import Task
from fourtex.batch.incremental import bundle_identity, sbm_header_params, sbm_job_params
from fourtex.bump.normals import load_normal_input, plausibility_warning
from fourtex.bump.sbm import sbm_pyramid
from fourtex.core.constants import DEFAULT_BUNDLE_COMPRESSION
from fourtex.core.errors import FourtexError
from fourtex.core.params import PreprocessParams, SBMJobParams
from fourtex.formats.bundle import write_bundle
from fourtex.formats.integrity import INTEGRITY_KEY, sbm_arrays_sha256
from fourtex.formats.sbmfile import write_sbm, write_sbm_text
from fourtex.io.hashing import sha256_file
from fourtex.io.images import read_image
from fourtex.preprocess.pipeline import preprocess_image

#: Defaults of the `sbm_job` parameters (also the CLI defaults).
JOB_DEFAULTS = sbm_job_params()


@contextmanager
def threads_for_job(threads: int | None):
    """numba and OpenImageIO use ``threads`` threads for the block (this thread's numba setting)."""
    if not threads:
        yield
        return
    before = numba.get_num_threads()
    oiio_before = oiio.get_int_attribute("threads", 0)
    numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    oiio.attribute("threads", int(threads))
    try:
        yield
    finally:
        numba.set_num_threads(before)
        oiio.attribute("threads", oiio_before)


def preprocess_job(task: Task, params: PreprocessParams, *, colorspace: str = "auto", workers: int | None = None,
                   sbm_params: dict | None = None, compression: str | None = None) -> dict:
    """Pre-process one texture into its bundle; never raises for bad input.

    Parameters
    ----------
    task : Task
        Source image and bundle path.
    params : PreprocessParams
    colorspace : {"auto", "srgb", "linear"}
    workers : int, optional
        Threads for this texture's FFTs and kernels.
    sbm_params : dict, optional
        Options of the bundle's SBM file for normal maps (see :func:`sbm_job`).
    compression : str, optional
        EXR compression of the bundle images (default ``zip:1``).

    Returns
    -------
    dict
        One job row: ``status`` ("ok" | "failed"), ``seconds``, ``width``, ``height``,
        ``channels``, ``memory_multiple``, ``normal_map``, ``timings`` and ``error``
        (text, for failures).
    """
    t0 = time.perf_counter()
    row = {"status": "failed", "seconds": 0.0, "width": None, "height": None, "channels": None,
           "memory_multiple": None, "normal_map": task.normal_map, "timings": {}, "error": None}
    try:
        p = params if isinstance(params, PreprocessParams) else PreprocessParams.from_dict(params)
        compression = compression or DEFAULT_BUNDLE_COMPRESSION
        identity = bundle_identity(p, colorspace=colorspace, normal_map=task.normal_map, sbm=sbm_params,
                                   compression=compression)
        t_read = time.perf_counter()
        digest = sha256_file(task.source)
        image = read_image(task.source, colorspace=colorspace, data=task.normal_map)
        row["timings"]["read"] = time.perf_counter() - t_read
        result = preprocess_image(image.pixels, params=p, alpha_channel=image.alpha_channel, workers=workers)
        row["timings"].update(result.timings)
        source = {"path": os.path.abspath(task.source), "sha256": digest,
                  "colorspace": image.colorspace, "alpha": image.alpha,
                  "alpha_channel": image.alpha_channel, "format": image.source_format,
                  "channel_names": list(image.channel_names)}
        extra = {}
        if task.normal_map:
            extra = _sbm_writer(task.source, {k: v for k, v in (sbm_params or {}).items() if k != "text"})
        t_write = time.perf_counter()
        manifest = write_bundle(result, task.output, source=source, extra_files=extra,
                                identity=identity, compression=compression)
        row["timings"]["write"] = time.perf_counter() - t_write
        row.update(status="ok", width=result.width, height=result.height, channels=result.channels,
                   memory_multiple=manifest["memory"]["total_multiple"])
    except FourtexError as e:
        row["error"] = str(e) if e.path == task.source else f"{task.source}: {e}"
    except (ValueError, OSError, MemoryError) as e:
        row["error"] = f"{task.source}: {type(e).__name__}: {e}"
    except Exception as e:  # a bug must not stop the batch either; keep the trace
        row["error"] = f"{task.source}: internal error: {e!r}\n{traceback.format_exc()}"
    finally:
        row["seconds"] = time.perf_counter() - t0
    return row


def _sbm_writer(source: str, sbm_params: dict) -> dict:
    """The bundle's ``normals.sbm`` writer: the same job as ``fourtex sbm``."""
    def write(path):
        row = sbm_job(source, path, dict(sbm_params))
        if row["status"] != "ok":
            raise FourtexError(f"SBM pre-processing failed: {row['error']}", source)

    return {"normals.sbm": write}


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
           "warnings": []}
    try:
        src = load_normal_input(path, input=p["input"], height_scale=p["height_scale"])
        learn = SBMJobParams.from_dict(p).learning()
        result = sbm_pyramid(src.normals, params=learn)
        meta = {
            "fourtex_version": __version__,
            "source": {"name": os.path.basename(str(path)), "sha256": src.sha256, "kind": src.kind,
                       "channels": src.channels, "format": src.source_format,
                       "replaced_normals": src.n_replaced},
            "params": sbm_header_params(p, src.kind),
            "learning": [{k: s[k] for k in ("level", "cycles_mean", "cycles_max", "capped")}
                         for s in result.stats],
            INTEGRITY_KEY: {"arrays_sha256": sbm_arrays_sha256(result.levels)},
        }
        write_sbm(out_path, result.levels, meta)
        text_out = None
        if p["text"]:
            text_out = str(out_path) + ".txt"
            write_sbm_text(text_out, result.levels, meta)
    except FourtexError as e:
        row["error"] = str(e)
    except OSError as e:
        row["error"] = f"{out_path}: cannot write ({e.strerror or e})"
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


def preprocess_task(task: Task, threads: int, *, params: dict, colorspace: str = "auto", sbm: dict | None = None,
                    compression: str | None = None) -> dict:
    """The ``preprocess`` batch job: :func:`preprocess_job` with ``threads`` threads."""
    with threads_for_job(threads):
        return preprocess_job(task, PreprocessParams.from_dict(params), colorspace=colorspace, workers=threads,
                              sbm_params=sbm, compression=compression)


def sbm_task(task: Task, threads: int, *, params: dict) -> dict:
    """The ``sbm`` batch job: :func:`sbm_job` with ``threads`` threads; never raises.

    A stale text export (``<output>.txt`` of an older SBM file) is removed when the SBM
    file is rewritten without ``text``.
    """
    with threads_for_job(threads):
        try:
            row = sbm_job(task.source, task.output, params)
        except Exception as e:  # keep going: one bad file must not stop the batch
            return {"status": "failed", "error": f"{task.source}: internal error {type(e).__name__}: {e}\n"
                                                 f"{traceback.format_exc()}"}
    row.pop("input", None)
    text = Path(task.output + ".txt")
    if row["status"] == "ok" and not sbm_job_params(params)["text"] and text.is_file():
        text.unlink()
    return row
