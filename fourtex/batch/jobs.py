"""The per-texture jobs of a batch: pre-process one texture into a bundle, or one normal map into an SBM file.

Each job is a pure function of plain picklable values (a task and parameters) that
returns one report row and never raises for bad input, so any executor
(:mod:`fourtex.batch.executors`) can run it. A failing texture returns a ``failed``
row; it never stops the others.
"""

from __future__ import annotations

import functools
import os
import time
import traceback
from pathlib import Path

from fourtex import __version__
from fourtex.batch.discover import Task
from fourtex.batch.executors import EXECUTORS
from fourtex.bump.normals import load_normal_input
from fourtex.bump.sbm import sbm_pyramid
from fourtex.core.errors import FourtexError
from fourtex.core.params import DEFAULT_MAX_CYCLES, DEFAULT_MAX_SAMPLES, PreprocessParams, SBMParams
from fourtex.formats.bundle import DEFAULT_COMPRESSION, FORMAT_VERSION, read_manifest, write_bundle
from fourtex.formats.sbmfile import VERSION as SBM_VERSION
from fourtex.formats.sbmfile import write_sbm, write_sbm_text
from fourtex.io.hashing import sha256_file
from fourtex.io.images import read_image
from fourtex.preprocess.pipeline import preprocess_image


def preprocess_job(task: Task, params: PreprocessParams, *, colorspace: str = "auto", force: bool = False,
                   workers: int | None = None, sbm_params: dict | None = None,
                   compression: str | None = None) -> dict:
    """Pre-process one texture into its bundle; never raises for bad input.

    Parameters
    ----------
    task : Task
        Source image and bundle path.
    params : PreprocessParams
    colorspace : {"auto", "srgb", "linear"}
    force : bool
        Rebuild even when the bundle is up to date.
    workers : int, optional
        Threads for this texture's FFTs and kernels.
    sbm_params : dict, optional
        Options of the bundle's SBM file for normal maps (see :func:`sbm_job`).
    compression : str, optional
        EXR compression of the bundle images (default ``zip:1``).

    Returns
    -------
    dict
        One report row: ``source``, ``bundle``, ``status`` ("ok" | "skipped" |
        "failed"), ``seconds``, ``width``, ``height``, ``channels``,
        ``memory_multiple``, ``timings`` and ``error`` (text, for failures).
    """
    t0 = time.perf_counter()
    row = {"source": task.source, "bundle": task.bundle, "status": "failed", "seconds": 0.0,
           "width": None, "height": None, "channels": None, "memory_multiple": None,
           "normal_map": task.normal_map, "timings": {}, "error": None}
    try:
        p = params if isinstance(params, PreprocessParams) else PreprocessParams.from_dict(params)
        compression = compression or DEFAULT_COMPRESSION
        digest = sha256_file(task.source)
        wanted = _identity(p, colorspace, task.normal_map, sbm_params, compression)
        if not force and Path(task.bundle, "manifest.json").exists():
            try:
                old = read_manifest(task.bundle)
                if old["source"].get("sha256") == digest and old.get("identity") == wanted:
                    row.update(status="skipped", width=old["width"], height=old["height"],
                               channels=old["channels"],
                               memory_multiple=old["memory"]["total_multiple"])
                    return row
            except FourtexError:
                pass  # unreadable old bundle: rebuild it
        t_read = time.perf_counter()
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
            extra = _sbm_writer(task.source, sbm_params or {})
        t_write = time.perf_counter()
        manifest = write_bundle(result, task.bundle, source=source, extra_files=extra,
                                identity=wanted, compression=compression)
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


def _identity(params: PreprocessParams, colorspace: str, normal_map: bool, sbm_params, compression: str) -> dict:
    """What must match for an existing bundle to be reused (besides the source hash)."""
    return {"params": params.to_dict(), "colorspace": colorspace, "normal_map": normal_map,
            "sbm": dict(sbm_params or {}) if normal_map else None,
            "sbm_version": SBM_VERSION if normal_map else None,
            "compression": compression, "format_version": FORMAT_VERSION, "tool": __version__}


def _sbm_writer(source: str, sbm_params: dict) -> dict:
    """The bundle's ``normals.sbm`` writer: the same job as ``fourtex sbm``."""
    def write(path):
        row = sbm_job(source, path, dict(sbm_params))
        if row["status"] != "ok":
            raise FourtexError(f"SBM pre-processing failed: {row['error']}", source)

    return {"normals.sbm": write}


#: Defaults of the `sbm_job` parameters (also the CLI defaults).
JOB_DEFAULTS = {"vectors": "auto", "seed": 0, "max_cycles": DEFAULT_MAX_CYCLES,
                "max_samples": DEFAULT_MAX_SAMPLES, "input": "auto", "height_scale": 1.0,
                "text": False}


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
        ``max_samples``, ``input`` ("auto" | "height" | "normal"), ``height_scale``,
        ``text`` (bool).

    Returns
    -------
    dict
        A report row: ``input``, ``output``, ``status`` ("ok" or "failed"), ``seconds``,
        ``error`` (None or the message), and when ok ``kind``, ``width``, ``height``,
        ``levels``, ``k`` (slots per level), ``replaced_normals``, ``sha256``,
        ``text_output`` and ``level_stats``. Bad input (a `FourtexError`) and write errors
        give a failed row; programming errors propagate.
    """
    t0 = time.perf_counter()
    p = dict(JOB_DEFAULTS)
    unknown = set(params or {}) - set(JOB_DEFAULTS)
    if unknown:
        raise ValueError(f"unknown sbm_job parameters {sorted(unknown)}")
    p.update(params or {})
    row = {"input": str(path), "output": str(out_path), "status": "failed", "seconds": 0.0, "error": None}
    try:
        src = load_normal_input(path, input=p["input"], height_scale=p["height_scale"])
        learn = SBMParams(vectors=p["vectors"], seed=p["seed"], max_cycles=p["max_cycles"],
                          max_samples=p["max_samples"])
        result = sbm_pyramid(src.normals, params=learn)
        params_out = result.params.to_dict()
        params_out["input"] = p["input"]
        if src.kind == "height":
            params_out["height_scale"] = float(p["height_scale"])
        meta = {
            "fourtex_version": __version__,
            "source": {"name": os.path.basename(str(path)), "sha256": src.sha256, "kind": src.kind,
                       "channels": src.channels, "format": src.source_format,
                       "replaced_normals": src.n_replaced},
            "params": params_out,
            "learning": [{k: s[k] for k in ("level", "cycles_mean", "cycles_max", "capped")}
                         for s in result.stats],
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
        row.update({"status": "ok", "kind": src.kind, "width": w, "height": h, "levels": len(result.levels),
                    "k": [lv.k for lv in result.levels], "replaced_normals": src.n_replaced,
                    "sha256": src.sha256, "text_output": text_out,
                    "level_stats": result.stats})
    row["seconds"] = time.perf_counter() - t0
    return row


def _preprocess_call(task: Task, threads: int, **kwargs) -> dict:
    return preprocess_job(task, workers=threads, **kwargs)


def _crashed_row(task: Task, exc: BaseException) -> dict:
    return {"source": task.source, "bundle": task.bundle, "status": "failed", "seconds": 0.0,
            "error": f"{task.source}: worker failed: {exc!r}"}


def run_batch(tasks: list[Task], params: PreprocessParams, *, jobs: int | None = None, colorspace: str = "auto",
              force: bool = False, progress=None, sbm_params: dict | None = None,
              compression: str | None = None, executor: str = "local") -> list[dict]:
    """Pre-process every task with an executor (default: ``jobs`` worker processes); rows in task order.

    ``progress`` is called with each finished row (for a progress bar).
    """
    fn = functools.partial(_preprocess_call, params=params, colorspace=colorspace, force=force,
                           sbm_params=sbm_params, compression=compression)
    return EXECUTORS.get(executor)(fn, tasks, jobs=jobs, progress=progress, on_crash=_crashed_row)
