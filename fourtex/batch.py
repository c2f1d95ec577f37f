"""Batch pre-processing: discover textures, run one pure job per texture, report.

Each texture is one call of :func:`preprocess_job` (arguments and result are
plain picklable values), so a process pool here, or any other executor later,
can run it unchanged. A failing texture returns a ``failed`` row; it never stops
the others.
"""

from __future__ import annotations

import fnmatch
import json
import multiprocessing
import os
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

from fourtex.errors import FourtexError
from fourtex.io import IMAGE_EXTENSIONS

NORMAL_MAP_PATTERNS = ("*_normal.*", "*_nrm.*", "*_n.*")


@dataclass(frozen=True)
class Task:
    """One texture to pre-process: its source and where its bundle goes."""

    source: str
    bundle: str
    normal_map: bool = False


def discover(paths, out_dir, *, normal_globs=()) -> list[Task]:
    """Expand files and folders (recursively, by image extension) into tasks.

    A file given directly lands at ``OUT/<stem>.ftex``; a file found under a
    folder lands at ``OUT/<path relative to that folder>/<stem>.ftex``.
    Raises FourtexError for a path that does not exist.
    """
    out_dir = Path(out_dir)
    tasks, seen = [], set()
    for p in paths:
        p = Path(p)
        if p.is_dir():
            found = sorted(f for f in p.rglob("*") if f.is_file() and f.suffix.lower() in IMAGE_EXTENSIONS
                           and not any(part.startswith(".") for part in f.relative_to(p).parts)
                           and ".ftex" not in {q.suffix for q in f.relative_to(p).parents})
            pairs = [(f, f.relative_to(p)) for f in found]
        elif p.exists():
            pairs = [(p, Path(p.name))]
        else:
            raise FourtexError("no such file or folder", str(p))
        for f, rel in pairs:
            key = os.path.realpath(f)
            if key in seen:
                continue
            seen.add(key)
            bundle = out_dir / rel.parent / f"{rel.stem}.ftex"
            tasks.append(Task(str(f), str(bundle), is_normal_map(f, normal_globs)))
    return tasks


def is_normal_map(path, extra_globs=()) -> bool:
    name = Path(path).name.lower()
    return any(fnmatch.fnmatch(name, g) for g in NORMAL_MAP_PATTERNS) or any(
        fnmatch.fnmatch(str(path), g) or fnmatch.fnmatch(Path(path).name, g) for g in extra_globs)


def preprocess_job(task: Task, params: dict, *, colorspace: str = "auto", force: bool = False,
                   workers: int | None = None, sbm_params: dict | None = None,
                   compression: str | None = None) -> dict:
    """Pre-process one texture into its bundle; never raises for bad input.

    Returns
    -------
    dict
        One report row: ``source``, ``bundle``, ``status`` ("ok" | "skipped" |
        "failed"), ``seconds``, ``width``, ``height``, ``channels``,
        ``memory_multiple``, ``timings`` and ``error`` (text, for failures).
    """
    from fourtex.bundle import DEFAULT_COMPRESSION, read_manifest, write_bundle
    from fourtex.io import read_image, sha256_file
    from fourtex.pipeline import normalise_params, preprocess_image

    t0 = time.perf_counter()
    row = {"source": task.source, "bundle": task.bundle, "status": "failed", "seconds": 0.0,
           "width": None, "height": None, "channels": None, "memory_multiple": None,
           "normal_map": task.normal_map, "timings": {}, "error": None}
    try:
        p = normalise_params(**params)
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
        result = preprocess_image(image.pixels, alpha_channel=image.alpha_channel, workers=workers, **p)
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


def _identity(params: dict, colorspace: str, normal_map: bool, sbm_params, compression: str) -> dict:
    """What must match for an existing bundle to be reused (besides the source hash)."""
    from fourtex import __version__
    from fourtex.bundle import FORMAT_VERSION
    from fourtex.sbmfile import VERSION as SBM_VERSION

    p = dict(params)
    p["frequencies"] = "all" if p["frequencies"] is None else p["frequencies"]
    return {"params": p, "colorspace": colorspace, "normal_map": normal_map,
            "sbm": dict(sbm_params or {}) if normal_map else None,
            "sbm_version": SBM_VERSION if normal_map else None,
            "compression": compression, "format_version": FORMAT_VERSION, "tool": __version__}


def _sbm_writer(source: str, sbm_params: dict) -> dict:
    """The bundle's ``normals.sbm`` writer: the same job as ``fourtex sbm``."""
    from fourtex.sbm import sbm_job

    def write(path):
        row = sbm_job(source, path, dict(sbm_params))
        if row["status"] != "ok":
            raise FourtexError(f"SBM pre-processing failed: {row['error']}", source)

    return {"normals.sbm": write}


def _init_worker(threads: int) -> None:
    try:
        import numba

        numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    except Exception:
        pass


def run_batch(tasks: list[Task], params: dict, *, jobs: int | None = None, colorspace: str = "auto",
              force: bool = False, progress=None, sbm_params: dict | None = None,
              compression: str | None = None) -> list[dict]:
    """Run every task, ``jobs`` at a time in worker processes; rows in task order.

    ``progress`` is called with each finished row (for a progress bar).
    """
    cores = os.cpu_count() or 1
    jobs = cores if jobs is None else max(1, int(jobs))
    jobs = min(jobs, max(1, len(tasks)))
    threads = max(1, cores // jobs)
    rows: list = [None] * len(tasks)
    if jobs == 1:
        for i, t in enumerate(tasks):
            rows[i] = preprocess_job(t, params, colorspace=colorspace, force=force, workers=threads,
                                     sbm_params=sbm_params, compression=compression)
            if progress:
                progress(rows[i])
        return rows
    # spawn, not fork: a parent that already ran a numba parallel kernel holds an
    # OpenMP runtime that must not be forked. Not forkserver either: on Python 3.11 its
    # server ignores the parent's sys.path and imports from the current folder, where
    # a source checkout's fourtex/ would shadow the installed package.
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_init_worker,
                             initargs=(threads,)) as pool:
        futures = {pool.submit(preprocess_job, t, params, colorspace=colorspace, force=force,
                               workers=threads, sbm_params=sbm_params, compression=compression): i
                   for i, t in enumerate(tasks)}
        for fut in as_completed(futures):
            i = futures[fut]
            try:
                rows[i] = fut.result()
            except Exception as e:  # the worker itself died (e.g. killed for memory)
                rows[i] = {"source": tasks[i].source, "bundle": tasks[i].bundle, "status": "failed",
                           "seconds": 0.0, "error": f"{tasks[i].source}: worker failed: {e!r}"}
            if progress:
                progress(rows[i])
    return rows


def write_report(path, rows: list[dict], *, params: dict) -> None:
    """Write the batch report (JSON) atomically."""
    from fourtex.io import atomic_path

    summary = {s: sum(1 for r in rows if r["status"] == s) for s in ("ok", "skipped", "failed")}
    doc = {"params": params, "summary": summary, "textures": rows}
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(doc, indent=1, default=str) + "\n")
