"""The ``preprocess`` batch job: one texture into its bundle (the unit every executor runs).

:func:`preprocess_job` is a pure function of plain picklable values (a task and
parameters) that returns one report row and never raises for bad input; a failing
texture gives a ``failed`` row and never stops the others. Whether it runs at all (the
bundle may be up to date) is decided before, by :mod:`fourtex.batch.incremental`.

This module imports only the pre-processing stack -- numpy, scipy.fft, OpenImageIO and
fourtex's own ``preprocess``, ``formats`` and ``io`` -- so a batch of colour textures
never loads numba, matplotlib, moderngl or dask (``tests/cli/test_imports.py``). A
normal map's bundle also holds an SBM file; its writer, :func:`fourtex.batch.jobs.sbm_file`
(numba), is looked up by name when the first normal map needs it.
"""

from __future__ import annotations

import os
import threading
import time
import traceback
import warnings
from contextlib import contextmanager

import OpenImageIO as oiio

from fourtex.batch.discover import Task
from fourtex.batch.incremental import bundle_identity
from fourtex.core.constants import DEFAULT_BUNDLE_COMPRESSION, DEFAULT_BUNDLE_STORAGE
from fourtex.core.errors import FourtexError, show_path
from fourtex.core.params import PreprocessParams
from fourtex.core.registry import Registry
from fourtex.formats.bundle import LARGE_BUNDLE_BYTES, LARGE_BUNDLE_MULTIPLE, projected_bytes, write_bundle
from fourtex.formats.storage import choose_storage
from fourtex.io.hashing import sha256_file
from fourtex.io.images import image_size, read_image
from fourtex.preprocess.pipeline import preprocess_image

#: The SBM file writer of normal-map bundles, by name: ``writer(source, path, params, threads)
#: -> row`` (imported on first use: it loads numba).
SBM_FILE_WRITERS: Registry = Registry("SBM file writer")
SBM_FILE_WRITERS.register_lazy("sbm", "fourtex.batch.jobs:sbm_file")

#: OpenImageIO's thread count is one process-wide setting: the first of the concurrent jobs
#: sets it, the last restores it (the thread executor gives every job the same count).
_OIIO_LOCK = threading.Lock()
_OIIO = {"users": 0, "saved": 0}


@contextmanager
def threads_for_job(threads: int | None, *, numba=None):
    """OpenImageIO -- and ``numba`` when a job passes the module (this thread's setting) -- use ``threads`` threads.

    A job that runs numba kernels passes its imported ``numba``; this module never
    imports it (pre-processing colour textures needs none).
    """
    if not threads:
        yield
        return
    before = numba.get_num_threads() if numba is not None else None
    if numba is not None:
        numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    with _OIIO_LOCK:
        if _OIIO["users"] == 0:
            _OIIO["saved"] = oiio.get_int_attribute("threads", 0)
            oiio.attribute("threads", int(threads))
        _OIIO["users"] += 1
    try:
        yield
    finally:
        if numba is not None:
            numba.set_num_threads(before)
        with _OIIO_LOCK:
            _OIIO["users"] -= 1
            if _OIIO["users"] == 0:
                oiio.attribute("threads", _OIIO["saved"])


#: Python warnings raised in a job go to its row (``warnings_into``), one list per thread. The
#: warnings module keeps process-wide state (``catch_warnings`` is not thread-safe: two jobs in
#: threads would restore each other's filters and showwarning), so the capture is a thread-local
#: sink behind one ``showwarning`` hook, and while any job runs an ``always`` filter stands first,
#: so a warning repeated at one code line reaches every texture's row, not only the first.
_WARN_LOCK = threading.Lock()
_WARN = {"users": 0, "shown": None, "filter": None}
_WARN_SINK = threading.local()


def _show_warning(message, category, filename, lineno, file=None, line=None):
    sink = getattr(_WARN_SINK, "sink", None)
    if sink is None:  # not in a job (or in another thread than the job's): as Python would
        _WARN["shown"](message, category, filename, lineno, file, line)
    else:
        sink.append(str(message))


@contextmanager
def warnings_into(row_warnings: list, source: str, limit: int = 5):
    """Python warnings raised in the block (in this thread) become ``<source>: <message>`` entries of ``row_warnings``.

    In a worker they were printed with their source lines to the terminal (issue 23); in
    the row they reach the report and the parent's ``warning:`` lines. Safe with jobs in
    several threads at once (see ``_WARN``).
    """
    with _WARN_LOCK:
        if _WARN["users"] == 0:
            _WARN["shown"] = warnings.showwarning
            warnings.showwarning = _show_warning
            warnings.filterwarnings("always")
            _WARN["filter"] = warnings.filters[0]
        _WARN["users"] += 1
    outer = getattr(_WARN_SINK, "sink", None)
    caught: list = []
    _WARN_SINK.sink = caught
    try:
        yield
    finally:
        _WARN_SINK.sink = outer
        with _WARN_LOCK:
            _WARN["users"] -= 1
            if _WARN["users"] == 0:
                warnings.showwarning = _WARN["shown"]
                try:
                    warnings.filters.remove(_WARN["filter"])
                except ValueError:  # someone reset the filters meanwhile
                    pass
        for message in caught:
            named = message.startswith(f"{show_path(source)}: ")  # a warning that names the file already
            text = message if named else f"{show_path(source)}: {message}"
            if text not in row_warnings and len(row_warnings) < limit:
                row_warnings.append(text)


def preprocess_job(task: Task, params: PreprocessParams, *, colorspace: str = "auto", workers: int | None = None,
                   sbm_params: dict | None = None, compression: str | None = None,
                   storage: str = DEFAULT_BUNDLE_STORAGE, max_bundle_bytes: int | None = None) -> dict:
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
        EXR compression of the bundle images (default ``auto``: per part).
    storage : {"auto", "half", "float"}
        How the bundle stores its numbers (:mod:`fourtex.formats.storage`).
    max_bundle_bytes : int, optional
        Refuse, before any work, a bundle projected above this many bytes (uncompressed,
        :func:`fourtex.formats.bundle.projected_bytes`); one projected above
        ``LARGE_BUNDLE_MULTIPLE`` times the source's float32 texels (and LARGE_BUNDLE_BYTES)
        gets a warning.

    Returns
    -------
    dict
        One job row: ``status`` ("ok" | "failed"), ``seconds``, ``width``, ``height``,
        ``channels``, ``memory_multiple``, ``normal_map``, ``timings``, ``warnings`` and
        ``error`` (text, for failures).
    """
    t0 = time.perf_counter()
    row = {"status": "failed", "seconds": 0.0, "width": None, "height": None, "channels": None,
           "memory_multiple": None, "normal_map": task.normal_map, "timings": {}, "warnings": [], "error": None}
    try:
        p = params if isinstance(params, PreprocessParams) else PreprocessParams.from_dict(params)
        compression = compression or DEFAULT_BUNDLE_COMPRESSION
        identity = bundle_identity(p, colorspace=colorspace, normal_map=task.normal_map, sbm=sbm_params,
                                   compression=compression, storage=storage)
        t_read = time.perf_counter()
        p.check_resources(*image_size(task.source))  # the memory estimate, from the header: before any work
        digest = sha256_file(task.source)
        image = read_image(task.source, colorspace=colorspace, data=task.normal_map)
        row["timings"]["read"] = time.perf_counter() - t_read
        h, w, nch = image.pixels.shape
        store = choose_storage(storage, source_format=image.source_format, colorspace=image.colorspace,
                               width=w, height=h, level0_is_source=p.level0_is_source,
                               spline=p.scheme == "spline")
        row["warnings"] += _size_check(task.source, projected_bytes(w, h, nch, p, store), p, max_bundle_bytes)
        result = preprocess_image(image.pixels, params=p, alpha_channel=image.alpha_channel, workers=workers)
        row["timings"].update(result.timings)
        source = {"path": os.path.abspath(task.source), "sha256": digest,
                  "colorspace": image.colorspace, "alpha": image.alpha,
                  "alpha_channel": image.file_alpha_channel, "format": image.source_format,
                  "channel_names": list(image.file_channel_names)}
        extra = {}
        if task.normal_map:
            extra = _sbm_writer(task.source, {k: v for k, v in (sbm_params or {}).items() if k != "text"}, workers)
        t_write = time.perf_counter()
        manifest = write_bundle(result, task.output, source=source, extra_files=extra,
                                identity=identity, compression=compression, storage=store)
        row["timings"]["write"] = time.perf_counter() - t_write
        row.update(status="ok", width=result.width, height=result.height, channels=result.channels,
                   memory_multiple=manifest["memory"]["total_multiple"])
    except FourtexError as e:
        row["error"] = str(e) if e.path == task.source else f"{task.source}: {e}"
    except ValueError as e:  # parameters the texture cannot take (its size, its values)
        row["error"] = f"{show_path(task.source)}: {e}"
    except OSError as e:
        where = f" ({show_path(e.filename)})" if e.filename and e.filename != task.source else ""
        row["error"] = f"{show_path(task.source)}: {e.strerror or e}{where}"
    except MemoryError:
        row["error"] = (f"{show_path(task.source)}: out of memory (more than this machine, its cgroup or "
                        f"`ulimit -v` allows; the estimate before the work said it would fit)")
    except Exception as e:  # noqa: BLE001 - a bug must not stop the batch either; keep the trace
        row["error"] = f"{task.source}: internal error: {e!r}\n{traceback.format_exc()}"
    finally:
        row["seconds"] = time.perf_counter() - t0
    return row


def _size_check(source: str, size: dict, params: PreprocessParams, limit: int | None) -> list[str]:
    """Refuse (FourtexError) a bundle projected above ``limit`` bytes; a warning for one above
    ``LARGE_BUNDLE_MULTIPLE`` times its source's float32 texels and ``LARGE_BUNDLE_BYTES``."""
    d = params.to_dict()
    option = (f"--frequencies {d['frequencies']}" if params.scheme == "thesis"
              else f"--budget {d['budget']} --terms {d['terms']}")  # the spline scheme's sets are sized by these
    what = (f"about {size['total'] / 2**20:,.1f} MiB uncompressed ({size['multiple']:,.1f}x the source's texels as "
            f"float32; frequency sets {size['sets'] / 2**20:,.1f} MiB with {option})")
    if limit is not None and size["total"] > limit:
        raise FourtexError(f"the bundle would take {what}, above --max-bundle-bytes {limit:,}; nothing written "
                           f"(ask for fewer frequencies)", source)
    if size["multiple"] > LARGE_BUNDLE_MULTIPLE and size["total"] > LARGE_BUNDLE_BYTES:
        return [f"{source}: the bundle will take {what}; --max-bundle-bytes refuses bundles above a size"]
    return []


def _sbm_writer(source: str, sbm_params: dict, threads: int | None) -> dict:
    """The bundle's ``normals.sbm`` writer: the same job as ``fourtex sbm``."""
    def write(path):
        row = SBM_FILE_WRITERS.get("sbm")(source, path, dict(sbm_params), threads)
        if row["status"] != "ok":
            raise FourtexError(f"SBM pre-processing failed: {row['error']}", source)

    return {"normals.sbm": write}


def preprocess_task(task: Task, threads: int, *, params: dict, colorspace: str = "auto", sbm: dict | None = None,
                    compression: str | None = None, storage: str = DEFAULT_BUNDLE_STORAGE,
                    max_bundle_bytes: int | None = None) -> dict:
    """The ``preprocess`` batch job: :func:`preprocess_job` with ``threads`` threads."""
    caught: list = []
    with threads_for_job(threads), warnings_into(caught, task.source):
        row = preprocess_job(task, PreprocessParams.from_dict(params), colorspace=colorspace, workers=threads,
                             sbm_params=sbm, compression=compression, storage=storage,
                             max_bundle_bytes=max_bundle_bytes)
    row["warnings"] = [w for w in row.get("warnings") or [] if w not in caught] + caught
    return row
