"""What accuracy costs in time: every filter against the ground truth on one scene (docs/design.md §9).

:func:`compare_scene` traces the scene's geometry once, then for each *row* (a
filter name, its options, a precision and a label) runs the filter over exactly the
same texture lookups ``(s, t, J)`` of the scene's textured objects, times only those
filter calls (median of ``runs``), composes the image and measures it against the
ground truths (docs/ground-truths.md): the ``reference`` filter with
``reconstruction="bilinear"`` (the primary truth, what EWA and hardware filters
reconstruct) and ``reconstruction="bandlimited"`` (the trigonometric interpolant,
what the Fourier terms assume). Each row is measured against both:

* ``rmse``, ``psnr`` (peak 1) and ``max_error`` in linear light over the textured
  pixels (background pixels are identical in every row and would only dilute them);
* ``flicker``: over ``frames`` frames of a sub-pixel camera pan
  (:func:`fourtex.preview.pipeline.pan_shift`), the RMS over pixels of the per-pixel temporal
  standard deviation of ``render - reference of that frame``. A constant error does
  not flicker; an error that changes sign from frame to frame does.

The band-limited metrics carry the suffix ``_bandlimited``. Each truth reports its
own convergence (a per-pixel error estimate); the RMS of that estimate over the
textured pixels is the truth's **noise floor**, and two rows whose RMSEs differ by
less than twice it are flagged as tied under that truth (by the triangle inequality
either could be the better one against the exact truth).

Rows are data (:class:`RowSpec`). :func:`default_rows` lists the standard set and
every provider added with :func:`register_rows`, so a later feature (e.g. GL
filters) adds its rows without touching this module; a scene that needs another kind of
comparison (bump mapping) has its own suite (:mod:`fourtex.analysis.suites`). A row's ``filter`` is a name
in :data:`fourtex.sampling.filters.FILTERS`, a peer in :data:`PEERS` (OpenImageIO
``TextureSystem``) or any callable with the filter signature.

:func:`write_report` turns the rows into ``results.json``, ``results.md``,
``contact_sheet.png``, one error heat map per row and ``pareto.png``; every file is
written under a temporary name and renamed into place.
"""

from __future__ import annotations

import json
import math
import os
import platform
import re
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
from PIL import Image, ImageDraw
from tqdm import tqdm

import fourtex.sampling.filters as F
from fourtex.analysis.metrics import flicker, max_error, psnr, rmse
from fourtex.analysis.plots import HEAT_SCALE, heat_panels, label_font, pareto_plot, save_png, to_srgb8
from fourtex.analysis.suites import SUITES, Suite
from fourtex.core.errors import FourtexError
from fourtex.io.atomic import atomic_path
from fourtex.preview.pipeline import pan_shift, trace_scene
from fourtex.sampling.filters import SampleCapWarning
from fourtex.sampling.oiio_peer import build_tx, sample_oiio

__all__ = [
    "RowSpec",
    "Row",
    "REFERENCE_ROW",
    "BANDLIMITED_ROW",
    "TRUTHS",
    "TruthMetrics",
    "N_SWEEP",
    "HARSHNESS_SWEEP",
    "HEAT_SCALE",
    "PEERS",
    "default_rows",
    "register_rows",
    "unregister_rows",
    "row_notes",
    "compare_scene",
    "write_report",
    "rmse",
    "psnr",
    "max_error",
    "flicker",
]

#: Frequencies per set swept for the fourier filter (the thesis's hardware cap was 256).
N_SWEEP = (8, 16, 32, 64, 128, 256)
#: Harshness values ``c`` swept (docs/design.md §4; 0.8 is the default).
HARSHNESS_SWEEP = (0.5, 0.65, 0.8, 1.0)
#: ``n`` used by the harshness, hybrid-K, ranking and precision rows.
SWEEP_N = 64
#: Default in-memory pre-processing of the fourier filter (docs/design.md §4, §5).
FOURIER_DEFAULTS = {"harshness": 0.8, "fourier_from_level": 1, "rank": "footprint"}
#: Frequencies stored per bin by the in-memory pre-processing when none is asked for.
DEFAULT_STORED = 256


# --------------------------------------------------------------------------- rows


@dataclass(frozen=True)
class RowSpec:
    """One row of the comparison: what to run and how to name it.

    Attributes
    ----------
    label : str
        Shown in the tables, the contact sheet and the plot; unique within a run.
    filter : str or callable
        A name in :data:`fourtex.sampling.filters.FILTERS` or :data:`PEERS`, or a callable
        ``fn(texture, s, t, J, *, sigma, precision, **options)``.
    options : dict
        Keyword options for the filter (e.g. ``{"frequencies": 64}``).
    precision : {"float64", "float32"}
    sweeps : tuple of str
        The sweeps this row belongs to (``"n"``, ``"harshness"``, ``"K"``,
        ``"rank"``, ``"precision"``, ``"peer"``, ...), for the report's notes.
    """

    label: str
    filter: Any
    options: dict = field(default_factory=dict)
    precision: str = "float64"
    sweeps: tuple = ()

    @property
    def filter_name(self) -> str:
        return self.filter if isinstance(self.filter, str) else getattr(self.filter, "__name__", "custom")

    @property
    def key(self) -> tuple:
        """Identity for de-duplication: the same filter, options and precision."""
        return (self.filter_name, tuple(sorted((k, repr(v)) for k, v in self.options.items())),
                self.precision)

    def params(self) -> dict:
        """JSON-friendly parameters: the options plus the precision."""
        p = {k: _jsonable(v) for k, v in sorted(self.options.items())}
        p["precision"] = self.precision
        return p


#: The primary ground truth: the bilinear reconstruction under the Gaussian (docs/ground-truths.md).
REFERENCE_ROW = RowSpec("reference", "reference", {}, "float64", ("reference",))
#: The second ground truth: the trigonometric interpolant under the same Gaussian.
BANDLIMITED_ROW = RowSpec("reference bandlimited", "reference", {"reconstruction": "bandlimited"}, "float64",
                          ("reference",))
#: Truth name -> its reference row, primary first. A suite with other truths (e.g. bump
#: shading) passes its own names to :func:`measured_row`.
TRUTHS = {"bilinear": REFERENCE_ROW, "bandlimited": BANDLIMITED_ROW}
#: Two rows whose RMSEs differ by less than this many noise floors are reported as tied.
TIE_FLOORS = 2.0


def _fourier_row(n, *, precision="float64", sweeps=(), **pre) -> RowSpec:
    """A fourier row at ``n`` frequencies; ``pre`` holds only non-default pre-processing."""
    opts = {"frequencies": int(n)}
    opts.update(pre)
    bits = [f"n={n}"]
    names = {"harshness": "c", "fourier_from_level": "K", "rank": ""}
    for k, v in pre.items():
        bits.append(f"{v}" if names.get(k, k) == "" else f"{names.get(k, k)}={v}")
    if precision != "float64":
        bits.append("f32")
    return RowSpec("fourier " + " ".join(bits), "fourier", opts, precision, tuple(sweeps))


def _builtin_rows(stored: int, quick: bool) -> list[RowSpec]:
    ns = [n for n in N_SWEEP if n <= stored] or [stored]
    sweep_n = SWEEP_N if SWEEP_N <= stored else ns[-1]
    if quick:
        qn = [n for n in (8, sweep_n, ns[-1])]
        rows = [RowSpec("trilinear", "trilinear", sweeps=("baseline",)),
                RowSpec("ewa", "ewa", sweeps=("baseline",))]
        rows += [_fourier_row(n, sweeps=("n",)) for n in dict.fromkeys(qn)]
        rows += [RowSpec("oiio-trilinear", "oiio-trilinear", precision="float32", sweeps=("peer",)),
                 RowSpec("oiio-aniso", "oiio-aniso", precision="float32", sweeps=("peer",))]
        return rows
    rows = [RowSpec("trilinear", "trilinear", sweeps=("baseline", "precision")),
            RowSpec("trilinear f32", "trilinear", precision="float32", sweeps=("precision",)),
            RowSpec("ewa", "ewa", sweeps=("baseline", "precision")),
            RowSpec("ewa f32", "ewa", precision="float32", sweeps=("precision",))]
    for n in ns:
        sw = ("n",) + (("harshness", "K", "rank", "precision") if n == sweep_n else ())
        rows.append(_fourier_row(n, sweeps=sw))
    rows.append(_fourier_row(sweep_n, precision="float32", sweeps=("precision",)))
    for c in HARSHNESS_SWEEP:
        if c != FOURIER_DEFAULTS["harshness"]:
            rows.append(_fourier_row(sweep_n, sweeps=("harshness",), harshness=c))
    rows.append(_fourier_row(sweep_n, sweeps=("K",), fourier_from_level=0))
    rows.append(_fourier_row(sweep_n, sweeps=("rank",), rank="magnitude"))
    rows += [RowSpec("oiio-trilinear", "oiio-trilinear", precision="float32", sweeps=("peer",)),
             RowSpec("oiio-aniso", "oiio-aniso", precision="float32", sweeps=("peer",))]
    return rows


#: name -> provider(stored, quick) -> list of RowSpec; see :func:`register_rows`.
_ROW_PROVIDERS: dict[str, Callable] = {"builtin": _builtin_rows}
#: name -> notes(rows) -> list of markdown lines, for the texture suite's report.
_ROW_NOTES: dict[str, Callable] = {}


def register_rows(name: str, provider: Callable, *, notes: Callable | None = None, replace: bool = False) -> None:
    """Add rows to :func:`default_rows` (e.g. from a bump-mapping feature).

    ``provider(stored: int, quick: bool) -> list[RowSpec]``: ``stored`` is the number
    of frequencies stored per bin, ``quick`` asks for a reduced set. Providers run in
    registration order after the built-in rows. ``notes(rows: list[Row]) -> list[str]``,
    if given, adds markdown lines to the texture suite's report (:func:`row_notes`),
    e.g. which device ran the rows or why there are none.
    """
    if not callable(provider):
        raise ValueError(f"provider must be callable, got {provider!r}")
    if notes is not None and not callable(notes):
        raise ValueError(f"notes must be callable, got {notes!r}")
    if name in _ROW_PROVIDERS and not replace:
        raise ValueError(f"a row provider named {name!r} is already registered")
    _ROW_PROVIDERS[name] = provider
    _ROW_NOTES.pop(name, None)
    if notes is not None:
        _ROW_NOTES[name] = notes


def unregister_rows(name: str) -> None:
    """Remove a row provider (no error if absent; the built-in rows stay)."""
    if name != "builtin":
        _ROW_PROVIDERS.pop(name, None)
        _ROW_NOTES.pop(name, None)


def row_notes(rows) -> list[str]:
    """Every row provider's notes on these measured rows, in registration order."""
    out: list[str] = []
    for notes in list(_ROW_NOTES.values()):
        out.extend(notes(rows))
    return out


def default_rows(*, stored: int = DEFAULT_STORED, quick: bool = False) -> list[RowSpec]:
    """The standard comparison rows (without the reference, which is always added).

    Trilinear and EWA (float64 and float32); fourier at ``n`` in :data:`N_SWEEP` up to
    ``stored``; at ``n = 64``: float32, harshness in :data:`HARSHNESS_SWEEP`, hybrid
    ``K = 0`` (``K = 1`` is the default), ``rank = "magnitude"`` (``"footprint"`` is
    the default); the OpenImageIO peers ``oiio-trilinear`` and ``oiio-aniso``; then
    every registered provider's rows. ``quick``: trilinear, EWA, fourier at 8, 64 and
    the largest n, and the peers.
    """
    stored = int(stored)
    if stored < 1:
        raise ValueError(f"stored must be a positive number of frequencies, got {stored!r}")
    rows: list[RowSpec] = []
    for provider in list(_ROW_PROVIDERS.values()):
        rows.extend(provider(stored, bool(quick)))
    return _dedupe(rows)


def _dedupe(rows) -> list[RowSpec]:
    seen, labels, out = set(), set(), []
    for r in rows:
        if not isinstance(r, RowSpec):
            raise ValueError(f"rows must be RowSpec instances, got {r!r}")
        if r.precision not in ("float64", "float32"):
            raise ValueError(f"row {r.label!r}: precision must be 'float64' or 'float32', got {r.precision!r}")
        if r.key in seen:
            continue
        if r.label in labels:
            raise ValueError(f"two different rows are labelled {r.label!r}")
        seen.add(r.key)
        labels.add(r.label)
        out.append(r)
    return out


# --------------------------------------------------------------------------- peers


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

    if f not in F.FILTERS:
        raise ValueError(f"row {spec.label!r}: unknown filter {f!r} (one of: "
                         f"{', '.join(sorted(F.FILTERS) + sorted(PEERS))})")
    fn = F.get_filter(f)
    return lambda s, t, J, **kw: fn(texture, s, t, J, **kw)


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class TruthMetrics:
    """A row's error against one ground truth (linear light, over the textured pixels)."""

    rmse: float
    psnr: float
    max_error: float
    flicker: float


@dataclass
class Row:
    """One measured row.

    Attributes
    ----------
    spec : RowSpec
    seconds : float
        Median wall time of the filter calls over the scene's lookups (all runs).
    run_seconds : list of float
    rmse, psnr, max_error, flicker : float
        Against the reference, linear light, over the textured pixels (``psnr`` is
        ``inf`` for the reference itself).
    pixels : int
        Lookups filtered per run (textured, valid pixels).
    image : ndarray (H, W, C)
        The composed frame (linear, premultiplied).
    error : ndarray (H, W)
        ``max_c |image - reference|``.
    mask : ndarray (H, W) bool
        The textured pixels the metrics cover.
    extra : dict
        E.g. the reference's sample statistics; a truth row also holds its
        ``noise_floor`` (RMS of the per-pixel error estimate over the textured pixels),
        ``max_error_estimate`` and ``unconverged`` pixels.
    truths : dict
        Truth name -> :class:`TruthMetrics`, the primary truth (``rmse`` ... above) first.
    errors : dict
        Truth name -> (H, W) ``max_c |image - that truth|``.
    """

    spec: RowSpec
    seconds: float
    run_seconds: list
    rmse: float
    psnr: float
    max_error: float
    flicker: float
    pixels: int
    image: np.ndarray
    error: np.ndarray
    mask: np.ndarray
    extra: dict = field(default_factory=dict)
    truths: dict = field(default_factory=dict)
    errors: dict = field(default_factory=dict)

    @property
    def label(self) -> str:
        return self.spec.label

    def metric(self, name: str, truth: str | None = None) -> float:
        """``rmse``/``psnr``/``max_error``/``flicker`` against ``truth`` (default the primary)."""
        if truth is None or truth not in self.truths:
            return getattr(self, name)
        return getattr(self.truths[truth], name)

    def to_json(self) -> dict:
        """The row as JSON-ready data (``psnr`` null when infinite)."""
        return {
            "label": self.spec.label,
            "filter": self.spec.filter_name,
            "params": self.spec.params(),
            "sweeps": list(self.spec.sweeps),
            "seconds": self.seconds,
            "run_seconds": list(self.run_seconds),
            "rmse": self.rmse,
            "psnr": self.psnr if math.isfinite(self.psnr) else None,
            "max_error": self.max_error,
            "flicker": self.flicker,
            **{f"{k}_{name}": (v if math.isfinite(v) else None) if k == "psnr" else v
               for name, m in list(self.truths.items())[1:]
               for k, v in (("rmse", m.rmse), ("psnr", m.psnr), ("max_error", m.max_error),
                            ("flicker", m.flicker))},
            "pixels": self.pixels,
            **({"extra": _jsonable(self.extra)} if self.extra else {}),
        }


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating,)):
        return float(v)
    if isinstance(v, (bool, int, float, str)) or v is None:
        return v
    return repr(v)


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
            opts["stats"] = st = {}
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


def stored_frequencies(scene) -> int:
    """Frequencies stored per bin for the scene's textures (bundles limit it; else 256)."""
    stored = DEFAULT_STORED
    for obj in scene.objects:
        b = getattr(obj.texture, "bundle", None) if obj.texture is not None else None
        if b is not None:
            try:
                stored = min(stored, int(b.sets.kx.shape[1]))
            except AttributeError:
                n = (getattr(b, "params", {}) or {}).get("frequencies")
                if isinstance(n, int):
                    stored = min(stored, n)
    return stored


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
    (name -> frames) adds further truths, each measured the same way (the extension
    point of a suite with more than one ground truth; the texture suite passes
    ``{"bandlimited": ...}``).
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


def check_counts(runs, frames) -> tuple[int, int]:
    """``runs`` and ``frames`` as ints >= 1 (ValueError naming the bad one)."""
    runs, frames = int(runs), int(frames)
    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs}")
    if frames < 1:
        raise ValueError(f"frames must be >= 1, got {frames}")
    return runs, frames


def _row_specs(scene, rows, truth_rows: list) -> list[RowSpec]:
    """The rows to run: the truths first, then ``rows`` (default :func:`default_rows`), de-duplicated."""
    specs = list(default_rows(stored=stored_frequencies(scene)) if rows is None else rows)
    keys = {r.key for r in truth_rows}
    return _dedupe(list(truth_rows) + [r for r in specs if r.key not in keys])


def _pan_frames(scene, frames: int, pan):
    """Trace every frame of the pan; returns (frames, textures by object, pan mask)."""
    traced = [_trace(scene, pan_shift(f, frames, pan)) for f in range(frames)]
    if not traced[0].mask.any():
        raise FourtexError("no textured pixels in view: nothing to compare",
                           str(scene.path) if scene.path else "scene")
    textures = {}
    for fr in traced:
        for lk in fr.trace.lookups:
            textures.setdefault(lk.object, lk.texture)
    # Pixels textured in every frame: where the temporal error is defined.
    pan_mask = np.logical_and.reduce([fr.mask for fr in traced])
    if not pan_mask.any():  # a pan that leaves no pixel textured throughout: use every one ever hit
        pan_mask = np.logical_or.reduce([fr.mask for fr in traced])
    return traced, textures, pan_mask


def _run_row(spec: RowSpec, textures: dict, traced: list, sigma: float, runs: int, bar):
    """Warm up, time ``runs`` filterings of frame 0, filter the other pan frames.

    Returns ``(times, reference sample stats or None, frames (F, H, W, C))``.
    """
    f0 = traced[0]
    fns = {obj: _prepare(spec, tex) for obj, tex in textures.items()}
    with warnings.catch_warnings():
        # The reference's sample-cap warning is recorded in the row's extra.
        warnings.simplefilter("ignore", SampleCapWarning)
        _warm(fns, f0, spec, sigma)
        times, stats = [], ({} if spec.filter == "reference" else None)
        out0 = None
        for r in range(runs):
            out, sec = _filter_frame(fns, f0, spec, sigma, stats if r == 0 else None)
            times.append(sec)
            out0 = out0 if out0 is not None else out
            if bar is not None:
                bar.update(1)
        imgs = [f0.trace.compose(out0)]
        for fr in traced[1:]:
            out, _ = _filter_frame(fns, fr, spec, sigma, None)
            imgs.append(fr.trace.compose(out))
            if bar is not None:
                bar.update(1)
    return times, stats, np.stack(imgs)


def compare_scene(scene, *, rows=None, runs: int = 3, frames: int = 4, size=None,
                  reference: RowSpec = REFERENCE_ROW, truths: dict | None = None,
                  reference_runs: int | None = 1, pan=(1.0, 1.0), progress: bool | None = False) -> list[Row]:
    """Measure every row against the ground truths on one scene.

    Parameters
    ----------
    scene : fourtex.preview.scene.Scene
    rows : list of RowSpec, optional
        Default :func:`default_rows` (capped at the frequencies the textures store).
        The truth rows are added first; duplicates are dropped.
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
        Progress bar on stderr: None = only on a TTY, False = never.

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
    """
    runs, frames = check_counts(runs, frames)
    if size is not None:
        scene = scene.with_size(size)
    extra_truths = {"bandlimited": BANDLIMITED_ROW} if truths is None else dict(truths)
    primary = next((n for n, r in TRUTHS.items() if r.key == reference.key), "reference")
    truth_rows = {primary: reference, **{n: r for n, r in extra_truths.items() if r.key != reference.key}}
    specs = _row_specs(scene, rows, list(truth_rows.values()))
    truth_of = {r.key: n for n, r in truth_rows.items()}
    traced, textures, pan_mask = _pan_frames(scene, frames, pan)
    f0 = traced[0]
    n_runs = {id(s): (runs if (s.key not in truth_of or reference_runs is None) else int(reference_runs))
              for s in specs}
    bar = _bar(sum(n_runs[id(s)] + frames - 1 for s in specs), progress)
    results: list[Row] = []
    truth_frames: dict = {}
    try:
        for spec in specs:
            if bar is not None:
                bar.set_description(spec.label[:24])
            times, stats, imgs = _run_row(spec, textures, traced, float(scene.sigma), n_runs[id(spec)], bar)
            extra = {}
            if spec.key in truth_of:
                truth_frames[truth_of[spec.key]] = imgs
                extra = _truth_extra(stats or {}, f0.mask, truth_of[spec.key])
            elif stats:
                stats.pop("error_image", None)
                extra = {"reference_samples": stats}
            others = {n: f for n, f in truth_frames.items() if n != primary}
            results.append(measured_row(spec, times, imgs, truth_frames[primary], f0.mask, pan_mask,
                                        pixels=sum(len(lk) for lk in f0.trace.lookups), extra=extra,
                                        truths=others, primary=primary))
    finally:
        if bar is not None:
            bar.close()
    # A truth row measured before a later truth existed: measure its own frames against it now.
    for row in results:
        own = row.extra.get("truth")
        for name, frames_ in truth_frames.items():
            if name not in row.truths and own is not None:
                row.truths[name], row.errors[name] = truth_metrics(truth_frames[own], frames_, f0.mask, pan_mask)
        row.truths = {n: row.truths[n] for n in truth_frames if n in row.truths}
        row.errors = {n: row.errors[n] for n in truth_frames if n in row.errors}
    return results


def _truth_extra(stats: dict, mask: np.ndarray, name: str) -> dict:
    """A truth row's convergence report: its noise floor over ``mask`` and its counts."""
    err = stats.pop("error_image", None)
    floor = float(np.sqrt(np.mean(err[mask] ** 2))) if err is not None and mask.any() else math.nan
    out = {"reference_samples": {k: v for k, v in stats.items()}}
    out["noise_floor"] = floor
    out["max_error_estimate"] = float(np.max(err[mask])) if err is not None and mask.any() else math.nan
    out["unconverged"] = int(stats.get("unconverged", 0))
    out["truth"] = name
    return out


def _bar(total, progress):
    if progress is False or total == 0:
        return None

    return tqdm(total=total, unit="step", file=sys.stderr, leave=False,
                disable=None if progress is None else False)


# --------------------------------------------------------------------------- report


def _slug(i: int, label: str) -> str:
    return f"{i:02d}_" + re.sub(r"[^A-Za-z0-9.=-]+", "_", label).strip("_").replace("=", "")


def heat_filename(i: int, row: Row) -> str:
    """File name of row ``i``'s error heat map."""
    return f"error_{_slug(i, row.label)}.png"


def contact_sheet(rows: list[Row], *, columns: int = 5, tile: int = 256) -> np.ndarray:
    """All rows' images (sRGB) in a grid, each labelled; RGB uint8.

    Tiles are scaled to about ``tile`` pixels on their long side (nearest-neighbour
    enlargement by an integer factor for small renders, box reduction for large ones).
    """
    H, W = rows[0].image.shape[:2]
    if max(W, H) > tile:
        f = tile / max(W, H)
        tw, th = max(1, round(W * f)), max(1, round(H * f))
    else:
        k = max(1, tile // max(W, H))
        tw, th = W * k, H * k
    font = label_font(13)
    strip = 18
    cols = max(1, min(columns, len(rows)))
    nrows = -(-len(rows) // cols)
    pad = 4
    tw_ = max(tw, 120)
    sheet = Image.new("RGB", (cols * (tw_ + pad) + pad, nrows * (th + strip + pad) + pad), (24, 24, 24))
    draw = ImageDraw.Draw(sheet)
    for i, row in enumerate(rows):
        img = Image.fromarray(to_srgb8(row.image), "RGB")
        img = img.resize((tw, th), Image.Resampling.NEAREST if tw >= W else Image.Resampling.BOX)
        x = pad + (i % cols) * (tw_ + pad)
        y = pad + (i // cols) * (th + strip + pad)
        sheet.paste(img, (x + (tw_ - tw) // 2, y + strip))
        label = row.label if row.spec is REFERENCE_ROW or i == 0 else f"{row.label}  {row.rmse:.4f}"
        draw.text((x + 2, y + 2), label, fill=(235, 235, 235), font=font)
    return np.asarray(sheet)


def _fmt(x: float, digits: int = 5) -> str:
    if x is None:
        return "—"
    if math.isinf(x):
        return "∞"
    return f"{x:.{digits}g}"


def truth_names(rows: list[Row]) -> list[str]:
    """The truths every row was measured against, primary first."""
    return list(rows[0].truths) if rows and rows[0].truths else []


def noise_floors(rows: list[Row]) -> dict:
    """Truth name -> noise floor (RMS per-pixel error estimate of that truth's reference row)."""
    out = {}
    for r in rows:
        name = r.extra.get("truth")
        if name is not None:
            out[name] = float(r.extra.get("noise_floor", math.nan))
    return out


def ties(rows: list[Row], truth: str, floor: float) -> dict:
    """Row index -> indices of the other rows whose RMSE (against ``truth``) is within ``TIE_FLOORS * floor``.

    Truth rows are left out (their own RMSE is 0 by definition).
    """
    if not (floor > 0 and math.isfinite(floor)):
        return {}
    idx = [i for i, r in enumerate(rows) if "truth" not in r.extra]
    out = {}
    for i in idx:
        near = [j for j in idx if j != i and abs(rows[i].metric("rmse", truth) - rows[j].metric("rmse", truth))
                < TIE_FLOORS * floor]
        if near:
            out[i] = near
    return out


#: Short names of the truths in table headers.
_SHORT = {"bilinear": "bil", "bandlimited": "bl"}


def key_rows(rows: list[Row]) -> list[Row]:
    """The rows a conclusion is about: baselines, peers, the default fourier row and the best fourier row per truth."""
    names = truth_names(rows) or [None]
    plain = [r for r in rows if "truth" not in r.extra]
    key = [r for r in plain if {"baseline", "peer"} & set(r.spec.sweeps)]
    four = [r for r in plain if r.spec.filter_name == "fourier" and r.spec.precision == "float64"]
    key += [r for r in four if r.spec.options.get("frequencies") == SWEEP_N and len(r.spec.options) == 1]
    for t in names:
        if four:
            key.append(min(four, key=lambda r: r.metric("rmse", t)))
    return list({id(r): r for r in key}.values())


def conclusions(rows: list[Row]) -> str:
    """One line: the RMSE ranking of the key rows under each truth, and which orders hold under both.

    Two rows closer than ``TIE_FLOORS`` noise floors of a truth are tied under it (``≈``).
    """
    names = truth_names(rows)
    if len(names) < 2:
        return ""
    floors = noise_floors(rows)
    key = key_rows(rows)

    def order(a, b, t):
        ra, rb = a.metric("rmse", t), b.metric("rmse", t)
        return "≈" if abs(ra - rb) < TIE_FLOORS * floors.get(t, 0.0) else ("<" if ra < rb else ">")

    ranks = []
    for t in names:
        srt = sorted(key, key=lambda r: r.metric("rmse", t))
        txt = srt[0].label + f" {srt[0].metric('rmse', t):.3g}" if srt else ""
        for a, b in zip(srt, srt[1:]):
            txt += f" {'≈' if order(a, b, t) == '≈' else '<'} {b.label} {b.metric('rmse', t):.3g}"
        ranks.append(f"{t}: {txt}")
    differ = []
    for i, a in enumerate(key):
        for b in key[i + 1:]:
            o = [order(a, b, t) for t in names]
            if len(set(o)) > 1:
                differ.append(f"{a.label} vs {b.label} (" + ", ".join(f"{t} {x}" for t, x in zip(names, o)) + ")")
    tail = ("every pairwise order holds under both truths" if not differ else
            "orders that hold under only one truth or tie under one: " + "; ".join(differ))
    return "**Conclusions** (RMSE, key rows) — " + "; ".join(ranks) + ". " + tail[0].upper() + tail[1:] + "."


def markdown(rows: list[Row], *, scene_name: str = "", runs: int = 3, frames: int = 4,
             reference_runs: int | None = 1, notes=()) -> str:
    """The report: a table of every row against every truth, the truths' noise floors and notes.

    ``notes``: further markdown lines for the notes section (e.g. :func:`row_notes`).
    """
    ref = rows[0]
    H, W = ref.image.shape[:2]
    names = truth_names(rows)
    extra_truths = names[1:]
    floors = noise_floors(rows)
    tied = {t: ties(rows, t, floors.get(t, math.nan)) for t in names}
    head = "| # | row | filter | params | seconds | ×ref time | RMSE | PSNR dB | max error | flicker |"
    rule = "|---:|---|---|---|---:|---:|---:|---:|---:|---:|"
    for t in extra_truths:
        sh = _SHORT.get(t, t)
        head += f" RMSE {sh} | PSNR {sh} | max {sh} | flicker {sh} |"
        rule += "---:|---:|---:|---:|"
    if floors:
        head += " ≈ (tied within the noise floor) |"
        rule += "---|"
    lines = [f"# fourtex compare: {scene_name}", "",
             f"{W}x{H} pixels, {ref.pixels} textured lookups per frame, {runs} timed run(s) per row "
             f"(reference: {reference_runs or runs}), flicker over {frames} frame(s) of a sub-pixel pan.", ""]
    if len(names) > 1:
        lines += [f"Every row is measured against {len(names)} ground truths (docs/ground-truths.md): "
                  f"plain columns against **{names[0]}** (`reference`), "
                  + ", ".join(f"*{_SHORT.get(t, t)}* columns against **{t}**" for t in extra_truths) + ".", ""]
    line = conclusions(rows)
    if line:
        lines += [line, ""]
    lines += [head, rule]
    for i, r in enumerate(rows):
        params = ", ".join(f"{k}={v}" for k, v in r.spec.params().items())
        rel = r.seconds / ref.seconds if ref.seconds > 0 else math.nan
        cells = (f"| {i} | {r.label} | {r.spec.filter_name} | {params} | {r.seconds:.4g} | {rel:.3g} | "
                 f"{_fmt(r.rmse)} | {_fmt(r.psnr, 4)} | {_fmt(r.max_error)} | {_fmt(r.flicker)} |")
        for t in extra_truths:
            cells += (f" {_fmt(r.metric('rmse', t))} | {_fmt(r.metric('psnr', t), 4)} | "
                      f"{_fmt(r.metric('max_error', t))} | {_fmt(r.metric('flicker', t))} |")
        if floors:
            marks = [f"{_SHORT.get(t, t)}: {','.join(map(str, tied[t][i]))}" for t in names if i in tied[t]]
            cells += f" {'; '.join(marks)} |"
        lines.append(cells)
    lines += ["", "## Notes", ""]
    for t in names:
        truth_row = next((r for r in rows if r.extra.get("truth") == t), None)
        if truth_row is None:
            continue
        fl = floors.get(t, math.nan)
        lines.append(f"- **Noise floor ({t})**: {_fmt(fl, 3)} RMS (max {_fmt(truth_row.extra.get('max_error_estimate'), 3)}) "
                     f"— the `{truth_row.label}` row's own per-pixel error estimate over the textured pixels, "
                     f"{truth_row.extra.get('unconverged', 0)} pixel(s) unconverged. Rows whose RMSEs differ by "
                     f"less than {TIE_FLOORS:g}x the floor are marked ≈: their order under this truth is not "
                     "measured (docs/ground-truths.md).")
    lines += ["- **Timing** covers only the filter calls over the scene's texture lookups: the same "
              "(s, t, J) of the same pixels for every row. Geometry is traced once and shared; numba "
              "compilation, in-memory Fourier pre-processing and `maketx` run in an untimed warm-up. "
              "`seconds` is the median of the timed runs (the references are timed "
              f"{reference_runs or runs} time(s): they are by far the slowest rows).",
              "- **Metrics** are in linear light (peak 1 for PSNR) over the textured pixels only "
              "(background is identical in every row). `reference` is the brute-force Gaussian "
              "integral of the bilinear reconstruction (`reference` filter) with the same sigma"
              + ("; `reference bandlimited` the trigonometric interpolant under the same Gaussian "
                 "(`reconstruction=\"bandlimited\"`)" if "bandlimited" in names else "")
              + ". A truth's error against itself is 0 by definition.",
              "- **Flicker**: for each frame of the pan, error = render − that frame's reference; the "
              "per-pixel temporal standard deviation of the error, RMS over the pixels textured in every frame.",
              "- **OpenImageIO peers** (`oiio-trilinear`, `oiio-aniso`) sample a `maketx` texture of the same "
              "source (float, periodic wrap, box filter) through `TextureSystem` with the same s, t and "
              "derivatives (2 sigma J, see `fourtex.sampling.oiio_peer`). Their time includes **one Python call per "
              "pixel** (the Python binding has no batched call), so it overstates what OIIO costs inside a "
              "C++ renderer; OIIO always computes in float32.",
              f"- **Heat maps** (`error_NN_*.png`): max over channels of |render − reference| per pixel, "
              f"linear light, colour map *inferno* on the fixed scale 0 (black) to {HEAT_SCALE} (yellow); "
              "larger errors saturate. Background pixels are 0."
              + (" One panel per truth, left to right: " + ", ".join(names) + "." if len(names) > 1 else ""),
              "- **Contact sheet**: each row's frame, sRGB; the label shows the row and its RMSE.",
              "- **Pareto plot**: RMSE versus seconds, log axes"
              + (", one panel per truth" if len(names) > 1 else "")
              + "; the references are the dashed vertical lines."]
    # float32 vs float64 pairs.
    pairs = []
    for r in rows:
        if r.spec.precision != "float32":
            continue
        twin = next((q for q in rows if q.spec.precision == "float64" and q.spec.filter == r.spec.filter
                     and q.spec.options == r.spec.options), None)
        if twin is not None:
            d = rmse(r.image, twin.image, mask=r.mask)
            m = max_error(r.image, twin.image, mask=r.mask)
            pairs.append(f"  - {twin.label}: float32 − float64 RMSE {d:.3g} (max {m:.3g}); RMSE vs reference "
                         f"{twin.rmse:.5g} → {r.rmse:.5g}; time {twin.seconds:.4g} s → {r.seconds:.4g} s")
    if pairs:
        lines += ["- **float32 versus float64** (same filter and options):"] + pairs
    lines += list(notes)
    sweep_notes = _sweep_notes(rows)
    if sweep_notes:
        lines += ["", "## Sweeps", ""] + sweep_notes
    lines.append("")
    return "\n".join(lines)


def _sweep_notes(rows: list[Row]) -> list[str]:
    out = []
    fr = [r for r in rows if r.spec.filter_name == "fourier" and r.spec.precision == "float64"]
    names = truth_names(rows) or [None]

    def both(r, m, digits=4):
        return " / ".join(f"{r.metric(m, t):.{digits}g}" for t in names)

    def line(title, sel, key):
        if len(sel) < 2:
            return
        vals = "; ".join(f"{key(r)}: RMSE {both(r, 'rmse')}, flicker {both(r, 'flicker')}, {r.seconds:.3g} s"
                         for r in sel)
        bests = " / ".join(key(min(sel, key=lambda r: r.metric("rmse", t))) for t in names)
        calms = " / ".join(key(min(sel, key=lambda r: r.metric("flicker", t))) for t in names)
        out.append(f"- **{title}** — {vals}. Lowest RMSE: {bests}; lowest flicker: {calms}.")

    if len(names) > 1:
        out.append("Values are given as " + " / ".join(names) + " truth.")
    line("frequencies n", [r for r in fr if "n" in r.spec.sweeps], lambda r: f"n={r.spec.options['frequencies']}")
    line("harshness c", [r for r in fr if "harshness" in r.spec.sweeps],
         lambda r: f"c={r.spec.options.get('harshness', FOURIER_DEFAULTS['harshness'])}")
    ks = [r for r in fr if "K" in r.spec.sweeps]
    line("hybrid K", ks,
         lambda r: f"K={r.spec.options.get('fourier_from_level', FOURIER_DEFAULTS['fourier_from_level'])}")
    if len(ks) > 1 and all(np.array_equal(ks[0].image, r.image) for r in ks[1:]):
        out.append("  - The K rows render identical images: no pixel of this scene at this size reads "
                   "level 0 (every LOD >= 1), where K = 0 and K = 1 differ. Render larger or closer to see K.")
    line("ranking", [r for r in fr if "rank" in r.spec.sweeps],
         lambda r: r.spec.options.get("rank", FOURIER_DEFAULTS["rank"]))
    base = {r.label: r for r in rows}
    if "trilinear" in base and "ewa" in base:
        out.append(f"- **baselines** — trilinear RMSE {both(base['trilinear'], 'rmse')}, "
                   f"EWA {both(base['ewa'], 'rmse')}.")
    return out


def write_report(rows: list[Row], out_dir, *, scene_name: str = "", runs: int = 3, frames: int = 4,
                 reference_runs: int | None = 1, notes=(), markdown_text: str | None = None) -> list[Path]:
    """Write ``results.json``, ``results.md``, ``contact_sheet.png``, heat maps, ``pareto.png``.

    ``notes`` are further markdown lines for ``results.md`` (see :func:`markdown`).

    Every file goes to a temporary name in ``out_dir`` and is renamed into place.
    ``markdown_text``: a suite's own ``results.md`` (default: :func:`markdown`, the
    texture filters' table and notes). Returns the paths written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    meta = {"scene": scene_name, "size": list(rows[0].image.shape[1::-1]), "runs": runs, "frames": frames,
            "truths": truth_names(rows), "noise_floors": noise_floors(rows), "tie_floors": TIE_FLOORS,
            "reference_runs": reference_runs or runs, "heat_scale": HEAT_SCALE,
            "machine": {"cpus": os.cpu_count(), "python": platform.python_version()}}
    data = [dict(r.to_json(), heat_map=heat_filename(i, r)) for i, r in enumerate(rows)]
    p = out / "results.json"
    with atomic_path(p) as tmp:
        tmp.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n")
    written.append(p)
    p = out / "results_meta.json"
    with atomic_path(p) as tmp:
        tmp.write_text(json.dumps(meta, indent=2) + "\n")
    written.append(p)
    p = out / "results.md"
    with atomic_path(p) as tmp:
        text = markdown_text if markdown_text is not None else markdown(
            rows, scene_name=scene_name, runs=runs, frames=frames, reference_runs=reference_runs, notes=notes)
        tmp.write_text(text, encoding="utf-8")
    written.append(p)
    p = out / "contact_sheet.png"
    save_png(p, contact_sheet(rows))
    written.append(p)
    names = truth_names(rows)
    for i, r in enumerate(rows):
        p = out / heat_filename(i, r)
        panels = [r.errors[t] for t in names if t in r.errors] if len(names) > 1 else [r.error]
        save_png(p, heat_panels(panels, names if len(panels) > 1 else None))
        written.append(p)
    p = out / "pareto.png"
    pareto_plot(rows, p, truths=names if len(names) > 1 else None)
    written.append(p)
    return written


@dataclass
class TextureComparison:
    """The texture suite's result: the measured rows, reference first, and the row providers' notes."""

    rows: list
    notes: list = field(default_factory=list)


def _run_texture_suite(scene, *, runs: int, frames: int, quick: bool) -> TextureComparison:
    rows = default_rows(stored=stored_frequencies(scene), quick=quick)
    measured = compare_scene(scene, rows=rows, runs=runs, frames=frames, progress=None)
    return TextureComparison(measured, row_notes(measured))


def _write_texture_suite(result: TextureComparison, out_dir, *, scene_name: str, runs: int, frames: int):
    return write_report(result.rows, out_dir, scene_name=scene_name, runs=runs, frames=frames,
                        notes=result.notes)


SUITES.register("texture", Suite("texture", 0, lambda scene: True, _run_texture_suite, _write_texture_suite))
