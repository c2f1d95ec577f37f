"""The compare engine: run rows, time them, measure every frame against the ground truths (docs/design.md §9).

Every suite measures the same way (:func:`measure_rows`): a suite-specific *runner*
renders one row over the frames of a sub-pixel camera pan
(:func:`fourtex.preview.pipeline.pan_shift`) and times ``runs`` repetitions of frame 0;
the engine measures each row against each truth row's frames:

* ``rmse``, ``psnr`` (peak 1) and ``max_error`` in linear light over the measured
  pixels (the suite's mask: textured, bump-mapped or every pixel);
* ``flicker``: over the frames of the pan, the RMS over pixels of the per-pixel
  temporal standard deviation of ``render - reference of that frame``. A constant
  error does not flicker; an error that changes sign from frame to frame does.

The truths come first; each is measured against the others too (the distance between
the truths). Metrics against the first truth are the plain ``rmse`` ...; the others
are in ``Row.truths``.

:func:`compare_scene` is the texture suite's runner: it traces the scene's geometry
once, then for each :class:`~fourtex.analysis.rows.RowSpec` runs the filter over exactly
the same texture lookups ``(s, t, J)`` of the scene's textured objects, times only
those filter calls and composes the frame, against two truths (docs/ground-truths.md):
the ``reference`` filter with ``reconstruction="bilinear"`` (the primary truth, what EWA
and hardware filters reconstruct) and with ``reconstruction="bandlimited"`` (the
trigonometric interpolant, what the Fourier terms assume). A row's ``filter`` is a name
in :data:`fourtex.sampling.filters.FILTERS`, a peer in :data:`PEERS` (OpenImageIO
``TextureSystem``) or any callable with the filter signature.
"""

from __future__ import annotations

import math
import sys
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from tqdm import tqdm

import fourtex.sampling.filters as F
from fourtex.analysis.metrics import flicker, max_error, psnr, rmse
from fourtex.analysis.results import Row, TruthMetrics
from fourtex.analysis.rows import (
    BANDLIMITED_ROW,
    REFERENCE_ROW,
    TRUTHS,
    RowContext,
    RowSpec,
    dedupe,
    row_table,
    spec_of,
)
from fourtex.core.errors import FourtexError
from fourtex.core.types import Size
from fourtex.preview.pipeline import pan_shift, trace_scene
from fourtex.preview.scene import Scene
from fourtex.sampling.filters import SampleCapWarning
from fourtex.sampling.oiio_peer import build_tx, sample_oiio

__all__ = ["RowRun", "measure_rows", "measured_row", "truth_metrics", "check_counts", "progress_bar", "PEERS",
           "compare_scene"]

# --------------------------------------------------------------------------- the engine


@dataclass
class RowRun:
    """What a suite's runner measured for one row.

    Attributes
    ----------
    times : list of float
        Seconds of each timed run of frame 0.
    frames : ndarray (F, H, W, C)
        Frame 0, then the other frames of the pan.
    masks : list of (H, W) bool, optional
        The pixels measured in each frame (None: the mask given to :func:`measure_rows`).
    extra : dict
        Kept in ``Row.extra``; a truth row's holds its convergence (``noise_floor``, ...).
    """

    times: list
    frames: np.ndarray
    masks: list | None = None
    extra: dict = field(default_factory=dict)


def check_counts(runs, frames) -> tuple[int, int]:
    """``runs`` and ``frames`` as ints >= 1 (ValueError naming the bad one)."""
    runs, frames = int(runs), int(frames)
    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs}")
    if frames < 1:
        raise ValueError(f"frames must be >= 1, got {frames}")
    return runs, frames


def progress_bar(total: int, progress: bool | None):
    """A tqdm bar on stderr (None: only on a terminal), or None for ``progress=False`` or nothing to do."""
    if progress is False or total == 0:
        return None
    return tqdm(total=total, unit="step", file=sys.stderr, leave=False,
                disable=None if progress is None else False)


def truth_metrics(imgs: np.ndarray, ref_frames: np.ndarray, mask: np.ndarray, pan_mask: np.ndarray):
    """(:class:`TruthMetrics`, (H, W) error image) of frames ``imgs`` against one truth's frames."""
    ref = ref_frames[0]
    m = TruthMetrics(rmse(imgs[0], ref, mask=mask), psnr(imgs[0], ref, mask=mask),
                     max_error(imgs[0], ref, mask=mask), flicker(imgs, ref_frames, mask=pan_mask))
    return m, np.max(np.abs(imgs[0] - ref), axis=-1) * mask


def measured_row(spec, times, imgs: np.ndarray, ref_frames: np.ndarray, mask: np.ndarray,
                 pan_mask: np.ndarray, *, pixels: int, extra: dict | None = None,
                 truths: dict | None = None, primary: str = "reference") -> Row:
    """A :class:`Row` from a row's timings and frames, measured against the reference frames.

    ``imgs`` and ``ref_frames`` are (F, H, W, C): frame 0 is the timed frame; the
    metrics cover ``mask`` (H, W) and the flicker ``pan_mask`` (pixels measured in
    every frame). ``ref_frames`` is the primary truth, named ``primary``; ``truths``
    (name -> frames) adds further truths, each measured the same way.
    """
    m, err = truth_metrics(imgs, ref_frames, mask, pan_mask)
    metrics, errors = {primary: m}, {primary: err}
    for name, frames in (truths or {}).items():
        if name != primary:
            metrics[name], errors[name] = truth_metrics(imgs, frames, mask, pan_mask)
    return Row(spec=spec, seconds=float(np.median(times)), run_seconds=[float(x) for x in times],
               rmse=m.rmse, psnr=m.psnr, max_error=m.max_error, flicker=m.flicker,
               pixels=int(pixels), image=imgs[0], error=err, mask=mask, extra=dict(extra or {}),
               truths=metrics, errors=errors)


def _pan_mask(masks: list) -> np.ndarray:
    """Pixels measured in every frame (where the temporal error is defined); every pixel ever measured
    when the pan leaves none measured throughout."""
    pan = np.logical_and.reduce(masks)
    return pan if pan.any() else np.logical_or.reduce(masks)


def measure_rows(specs: list, run_row: Callable, *, runs: int, frames: int, truths: dict,
                 reference_runs: int | None = 1, mask: np.ndarray | None = None,
                 progress: bool | None = False) -> list[Row]:
    """Run and measure every row: the engine of every suite.

    Parameters
    ----------
    specs : list
        The rows (any suite's row type), the truths first (primary first).
    run_row : callable
        ``run_row(row, runs, bar) -> RowRun``: times ``runs`` renders of frame 0, renders
        ``frames - 1`` more, calling ``bar.update(1)`` after each when ``bar`` is not None.
    runs, frames : int
        Timed runs per row and frames of the pan.
    truths : dict
        Truth name -> its row (the primary first); matched to ``specs`` by filter,
        options and precision.
    reference_runs : int or None
        Timed runs of each truth row (None: ``runs``).
    mask : (H, W) bool, optional
        The pixels measured, when the runner does not return masks; otherwise the first
        row's masks (the primary truth's) are used for every row.
    progress : bool or None
        Progress bar on stderr: None = only on a terminal, False = never.

    Returns
    -------
    list of Row
        In the order of ``specs``; ``truths`` of every row in the order of ``truths``.

    Raises
    ------
    FourtexError
        The first row measures no pixel.
    ValueError
        The first row is not the primary truth.
    """
    truth_of = {spec_of(r).key: n for n, r in truths.items()}
    primary = next(iter(truths))
    n_runs = [runs if (spec_of(s).key not in truth_of or reference_runs is None) else int(reference_runs)
              for s in specs]
    bar = progress_bar(sum(n + frames - 1 for n in n_runs), progress)
    results: list[Row] = []
    truth_frames: dict = {}
    mask0: np.ndarray | None = None
    pan_mask: np.ndarray | None = None
    try:
        for spec, n in zip(specs, n_runs, strict=True):
            label = spec_of(spec).label
            if bar is not None:
                bar.set_description(label[:24])
            run = run_row(spec, n, bar)
            if mask0 is None:
                masks = run.masks if run.masks is not None else [mask]
                mask0, pan_mask = masks[0], _pan_mask(masks)
                assert mask0 is not None  # a run's masks are arrays (for mypy)
                if not mask0.any():
                    raise FourtexError("no pixels measured in the first row's frame: nothing to compare", label)
            assert mask0 is not None and pan_mask is not None  # set by the first row
            name = truth_of.get(spec_of(spec).key)
            if name is not None:
                truth_frames[name] = run.frames
            if primary not in truth_frames:
                raise ValueError(f"the first row must be the primary truth {primary!r}, got {label!r}")
            others = {t: f for t, f in truth_frames.items() if t != primary}
            results.append(measured_row(spec_of(spec), run.times, run.frames, truth_frames[primary], mask0,
                                        pan_mask, pixels=int(mask0.sum()), extra=run.extra, truths=others,
                                        primary=primary))
    finally:
        if bar is not None:
            bar.close()
    # A truth row measured before a later truth existed: measure its own frames against it now.
    if mask0 is None or pan_mask is None:  # no rows: nothing measured
        return results
    for row in results:
        own = row.extra.get("truth")
        for name, frames_ in truth_frames.items():
            if name not in row.truths and own is not None:
                row.truths[name], row.errors[name] = truth_metrics(truth_frames[own], frames_, mask0, pan_mask)
        row.truths = {n: row.truths[n] for n in truth_frames if n in row.truths}
        row.errors = {n: row.errors[n] for n in truth_frames if n in row.errors}
    return results


# --------------------------------------------------------------------------- texture lookups


def _oiio_peer(mode: str):
    def prepare(texture):
        tx = build_tx(texture)  # built (or found in the cache) before any timing

        def fn(s, t, J, *, sigma, precision, **options):
            return sample_oiio(tx, s, t, J, mode=mode, sigma=sigma, **options)

        return fn

    return prepare


#: Peer name -> ``prepare(texture) -> fn(s, t, J, *, sigma, precision, **options)``.
#: Preparation (e.g. ``maketx``) is not timed.
PEERS: dict[str, Callable] = {"oiio-trilinear": _oiio_peer("trilinear"),
                              "oiio-aniso": _oiio_peer("aniso")}


def _prepare(spec: RowSpec, texture):
    """A callable ``fn(s, t, J, *, sigma, precision, **options)`` for one texture."""
    f = spec.filter
    if callable(f):
        return lambda s, t, J, **kw: f(texture, s, t, J, **kw)
    if f in PEERS:
        return PEERS[f](texture)
    try:
        F.check_filter_name(f)
    except ValueError as e:
        raise ValueError(f"row {spec.label!r}: {e}, or a peer: {', '.join(sorted(PEERS))}") from None
    fn = F.get_filter(f)
    return lambda s, t, J, **kw: fn(texture, s, t, J, **kw)


@dataclass
class _Frame:
    trace: Any
    mask: np.ndarray


def _trace(scene, shift):
    tr = trace_scene(scene, shift=shift)
    H, W = tr.camera.height, tr.camera.width
    m = np.zeros(H * W, dtype=bool)
    for lk in tr.lookups:
        m[lk.index] = True
    return _Frame(tr, m.reshape(H, W))


def _filter_frame(fns, frame: _Frame, spec: RowSpec, sigma: float, stats: dict | None):
    """Run the row's filter over every lookup of a frame; returns ({obj: out}, seconds).

    For a reference row with ``stats``, ``stats["error_image"]`` is the (H, W) per-pixel
    error estimate the reference reports.
    """
    out, total = {}, 0.0
    if spec.filter == "reference" and stats is not None:
        cam = frame.trace.camera
        stats["error_image"] = err_img = np.zeros(cam.width * cam.height)
    for lk in frame.trace.lookups:
        if len(lk) == 0:
            out[lk.object] = np.zeros((0, lk.texture.channels))
            continue
        opts = dict(spec.options)
        if spec.filter == "reference" and stats is not None:
            st: dict[str, Any] = {}
            opts["stats"] = st
        t0 = time.perf_counter()
        out[lk.object] = fns[lk.object](lk.s, lk.t, lk.J, sigma=sigma, precision=spec.precision, **opts)
        total += time.perf_counter() - t0
        if spec.filter == "reference" and stats is not None:
            e = st.get("error")
            if e is not None:
                err_img[lk.index] = np.nan_to_num(np.asarray(e, dtype=np.float64), nan=0.0)
            for k, v in st.items():
                if not isinstance(v, (int, np.integer)):
                    continue
                # Per-object counts add up; the per-pixel maximum is a maximum.
                agg = max if k == "max_samples_per_pixel" else (lambda a, b: a + b)
                stats[k] = agg(stats.get(k, 0), int(v))
    if spec.filter == "reference" and stats is not None:
        stats["error_image"] = err_img.reshape(frame.trace.camera.height, frame.trace.camera.width)
    return out, total


def _warm(fns, frame: _Frame, spec: RowSpec, sigma: float):
    """Compile numba kernels and build in-memory pre-processing outside the timing."""
    for lk in frame.trace.lookups:
        k = min(len(lk), 16)
        if k == 0:
            continue
        fns[lk.object](lk.s[:k], lk.t[:k], lk.J[:k], sigma=sigma, precision=spec.precision,
                       **spec.options)


def _pan_frames(scene, frames: int, pan):
    """Trace every frame of the pan; returns (frames, textures by object)."""
    traced = [_trace(scene, pan_shift(f, frames, pan)) for f in range(frames)]
    if not traced[0].mask.any():
        raise FourtexError("no textured pixels in view: nothing to compare",
                           str(scene.path) if scene.path else "scene")
    textures: dict[int, Any] = {}
    for fr in traced:
        for lk in fr.trace.lookups:
            textures.setdefault(lk.object, lk.texture)
    return traced, textures


def _truth_extra(stats: dict, mask: np.ndarray, name: str) -> dict:
    """A truth row's convergence report: its noise floor over ``mask`` and its counts."""
    err = stats.pop("error_image", None)
    floor = float(np.sqrt(np.mean(err[mask] ** 2))) if err is not None and mask.any() else math.nan
    out: dict[str, Any] = {"reference_samples": dict(stats.items())}
    out["noise_floor"] = floor
    out["max_error_estimate"] = float(np.max(err[mask])) if err is not None and mask.any() else math.nan
    out["unconverged"] = int(stats.get("unconverged", 0))
    out["truth"] = name
    return out


def _lookup_runner(textures: dict, traced: list, sigma: float, truth_of: dict):
    """The texture suite's ``run_row``: the row's filter over the traced lookups, composed into frames."""
    f0 = traced[0]
    masks = [fr.mask for fr in traced]

    def run_row(spec: RowSpec, runs: int, bar) -> RowRun:
        fns = {obj: _prepare(spec, tex) for obj, tex in textures.items()}
        with warnings.catch_warnings():
            # The reference's sample-cap warning is recorded in the row's extra.
            warnings.simplefilter("ignore", SampleCapWarning)
            _warm(fns, f0, spec, sigma)
            times: list[float] = []
            stats: dict[str, Any] | None = {} if spec.filter == "reference" else None
            out0 = None
            for r in range(runs):
                out, sec = _filter_frame(fns, f0, spec, sigma, stats if r == 0 else None)
                times.append(sec)
                out0 = out0 if out0 is not None else out
                if bar is not None:
                    bar.update(1)
            colors = [out0]
            for fr in traced[1:]:
                out, _ = _filter_frame(fns, fr, spec, sigma, None)
                colors.append(out)
                if bar is not None:
                    bar.update(1)
        # The one place compare turns filtered texels into frames.
        imgs = np.stack([fr.trace.compose(c) for fr, c in zip(traced, colors, strict=True)])
        extra = {}
        if spec.key in truth_of:
            extra = _truth_extra(stats or {}, f0.mask, truth_of[spec.key])
        elif stats:
            stats.pop("error_image", None)
            extra = {"reference_samples": stats}
        return RowRun(times, imgs, masks, extra)

    return run_row


def _row_specs(scene, rows, truth_rows: list) -> list[RowSpec]:
    """The rows to run: the truths first, then ``rows`` (default: the texture suite's row table), de-duplicated."""
    if rows is None:
        rows = row_table("texture").rows(RowContext.for_scene(scene))
    keys = {r.key for r in truth_rows}
    return dedupe(list(truth_rows) + [r for r in rows if r.key not in keys])


def compare_scene(scene: Scene, *, rows: Sequence[RowSpec] | None = None, runs: int = 3, frames: int = 4,
                  size: Size | None = None, reference: RowSpec = REFERENCE_ROW,
                  truths: Mapping[str, RowSpec] | None = None, reference_runs: int | None = 1,
                  pan: tuple[float, float] = (1.0, 1.0), progress: bool | None = False) -> list[Row]:
    """Measure every texture row against the ground truths on one scene.

    Parameters
    ----------
    scene : fourtex.preview.scene.Scene
    rows : list of RowSpec, optional
        Default: the texture suite's rows (:func:`fourtex.analysis.texture_compare.default_rows`,
        capped at the frequencies the textures store). The truth rows are added first;
        duplicates are dropped.
    runs : int
        Timed runs per row; ``seconds`` is their median. Only the filter calls over
        the scene's lookups are timed (geometry is traced once and shared; numba
        compilation and in-memory pre-processing happen in an untimed warm-up).
    frames : int
        Frames of the sub-pixel pan for ``flicker`` (frame 0 is the timed frame;
        1 gives flicker 0).
    size : (W, H), optional
        Override the scene's image size.
    reference : RowSpec
        The primary ground truth (default: the ``reference`` filter, bilinear); its
        metrics are the plain ``rmse``, ``psnr``, ``max_error``, ``flicker``.
    truths : dict, optional
        Further truths, name -> RowSpec (default ``{"bandlimited": BANDLIMITED_ROW}``;
        ``{}`` for the primary only). Every row is measured against each.
    reference_runs : int or None
        Timed runs of each truth row (default 1: they are by far the slowest rows);
        None uses ``runs``.
    pan : (float, float)
        Pan direction in pixels over the whole sequence (see :func:`fourtex.preview.pipeline.pan_shift`).
    progress : bool or None
        Progress bar on stderr: None = only on a terminal, False = never.

    Returns
    -------
    list of Row
        The truths first (primary, then the others), then the rows in order.

    Raises
    ------
    FourtexError
        The scene has no textured pixels to compare.
    ValueError
        Bad ``runs``, ``frames`` or rows.

    Examples
    --------
    EWA against the reference on a grey texture, where every filter is exact:

    >>> import pathlib, tempfile
    >>> import numpy as np
    >>> from fourtex.analysis.measure import compare_scene
    >>> from fourtex.analysis.rows import RowSpec
    >>> from fourtex.io.images import write_image
    >>> from fourtex.preview.scene import loads_scene
    >>> tmp = tempfile.TemporaryDirectory()
    >>> grey = pathlib.Path(tmp.name) / "grey.png"
    >>> write_image(grey, np.full((16, 16, 3), 0.5))
    >>> scene = loads_scene(f'''
    ... camera = {{position = [0, 1, 0], look_at = [0, 0, -4], size = [8, 8]}}
    ... [[object]]
    ... type = "plane"
    ... origin = [0, 0, 0]
    ... edge_u = [1, 0, 0]
    ... edge_v = [0, 0, 1]
    ... infinite = true
    ... texture = "{grey.as_posix()}"
    ... ''')
    >>> rows = compare_scene(scene, rows=[RowSpec("ewa", "ewa")], runs=1, frames=1, truths={})
    >>> [(row.label, round(row.rmse, 9)) for row in rows]
    [('reference', 0.0), ('ewa', 0.0)]
    >>> tmp.cleanup()
    """
    runs, frames = check_counts(runs, frames)
    if size is not None:
        scene = scene.with_size(size)
    extra_truths = {"bandlimited": BANDLIMITED_ROW} if truths is None else dict(truths)
    primary = next((n for n, r in TRUTHS.items() if r.key == reference.key), "reference")
    truth_rows = {primary: reference, **{n: r for n, r in extra_truths.items() if r.key != reference.key}}
    specs = _row_specs(scene, rows, list(truth_rows.values()))
    traced, textures = _pan_frames(scene, frames, pan)
    truth_of = {r.key: n for n, r in truth_rows.items()}
    run_row = _lookup_runner(textures, traced, float(scene.sigma), truth_of)
    return measure_rows(specs, run_row, runs=runs, frames=frames, truths=truth_rows, reference_runs=reference_runs,
                        progress=progress)
