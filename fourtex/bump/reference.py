"""The converged shade-averaging reference: refine until successive estimates agree, where they still change.

:func:`fourtex.bump.shading.shade_bump` with ``method="reference"`` shades the
renormalised bilinear normals on one lattice of ``reference_spacing`` texels inside the
pixel's footprint. The integrand is sharp: a mirror-like plate reflects a sun of one
environment texel (radiance 60 in ``sky.exr``), and where the normals turn fast (1.46 rad
inside one texel at a reed's crease) its streak is ~0.02 texel wide, so uniform lattices
of 1/16 and 1/32 texel still differ by 0.036 RMS on the full reeded frame. This driver
refines only where needed (docs/bump-reference.md has the measurements):

* **Tiled footprints** (wide ones, ``sigma * l2 >= TEXEL_SUM_MIN_STD``, whose first three
  levels fit ``bump_max_samples``): the footprint's window is cut into square tiles of
  TILE_STEPS x TILE_STEPS points of the first lattice (spacing ``h``). A node is such a
  rectangle of points with spacings ``(dx, dy)`` shaded on three nested levels -- its
  lattice, the midpoints and the quarter points along its **axis** (the direction its
  normals turn most) -- so each node has two successive pairs of estimates of its mean.
  While the pixel's error estimate exceeds ``tolerance``, each round splits the leaves
  whose weighted change exceeds their share of the tolerance by at least SELECT of the
  worst leaf's excess into four along their axis (worst first; a split that would pass
  ``bump_max_samples`` stops the pixel: **capped**), down to ``refinements`` splits. A
  leaf may also have missed a highlight narrower than its spacing: its normals lie in
  cones (per texel-cell piece: bilinear normals are positive combinations of the
  piece's corner normals; reflection at most doubles angles), whose lat-long box on a
  max mip of the environment (:func:`max_mip`) bounds what it can read; until a sample
  reached SEEN times that bound, the shortfall over 4 TILE_STEPS (one of its columns) counts as
  a possible **hidden** contribution, both in its excess and in the error estimate.
  Phong shading has no environment and no hidden term.
* **Other footprints** (narrow screen grids, and huge ones): per pixel, whole lattices
  at ``h``, ``h / sqrt 2``, ``h / 2``, then ``2 refinements`` more ``sqrt 2`` steps while
  either of the pixel's last two successive pairs differs by more than ``tolerance``
  (a pixel at the cap stops after the first three: capped).

A pixel's **error estimate** is the larger of its last two successive changes (tiled: the
leaves' signed changes of their means, weighted as in the estimate, plus the hidden
terms), max over channels; pixels above ``tolerance`` are **unconverged**. It is an
estimate, not a bound (``tests/bump/test_reference_converged.py`` checks it against an
exact reference of the reeded map, whose normals do not vary along ``t``).
"""

from __future__ import annotations

import itertools
import math
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np
from tqdm import tqdm

from fourtex.bump import reference_tiles
from fourtex.bump.envbound import MaxMip, cone_bound, max_mip, placeholder_mip
from fourtex.bump.reference_tiles import BASE_LEVELS, TileOptions, TilePixels, kernel_tables, new_outputs, tiled_kernel
from fourtex.bump.shading import (
    MAX_REFERENCE_SPACING,
    REFERENCE_MAX_SAMPLES,
    REFERENCE_MIN_SAMPLES,
    REFERENCE_SPACING,
    TEXEL_SUM_MIN_STD,
    WINDOW,
    BumpStats,
    _Frames,
    shade_bump,
)
from fourtex.sampling.footprint import footprint

__all__ = ["DEFAULT_TOLERANCE", "DEFAULT_REFINEMENTS", "REFINE_FACTOR", "ReferenceReport", "max_mip", "cone_bound",
           "converged_reference", "capped_pixels", "reference_sample", "QUICK_SAMPLE_PIXELS",
           "QUICK_MAX_SAMPLES"]

#: Agreement wanted between successive estimates, linear radiance per channel. The sky's
#: sun reaches ~3.6 in the sample scenes; 1e-2 is 0.3 % of it and about 1/40 of the
#: bump rows' RMSEs (0.2-0.7), so the floor it leaves cannot reorder them.
DEFAULT_TOLERANCE = 1e-2
#: Splits of a tiled node (its finest spacing along its axis h / 4^(1 + R): 0.002 texel at
#: h = 0.5); per-pixel refinement runs 2 R more sqrt 2 steps. Measured on 12 of the
#: hardest full-frame reeded pixels: 3 and 5 give the same result (0.0007 RMS from exact).
DEFAULT_REFINEMENTS = 3
#: Spacing divisor per step: sqrt 2 doubles the samples (as the texture reference does).
REFINE_FACTOR = math.sqrt(2.0)
#: Pixels of a frame ``compare --quick`` converges the bump reference on (``reference_sample``:
#: a regular lattice of every s-th column and row): at quick's 128² frames about 700
#: plate pixels of the sample scenes, 10 s of CPU per frame at the default tolerance.
QUICK_SAMPLE_PIXELS = 1024
#: The sample cap of quick's reference: a 128² frame's footprints cover 4x the texels of
#: the 256² one's, and at the default 2^18 most of its pixels stop at the cap (reeded, 713
#: pixels: 405 unconverged, floor 0.046, 11.8 s CPU); at 2^20 none (floor 0.008, 9.5 s).
QUICK_MAX_SAMPLES = 1 << 20


@dataclass
class ReferenceReport:
    """Convergence of :func:`converged_reference` for N pixels.

    Attributes
    ----------
    error : ndarray (N,)
        Estimated error per pixel: max over channels and over the last two pairs of
        successive estimates of their difference.
    spacing : ndarray (N,)
        The finest spacing each pixel was shaded at, level-0 texels.
    unconverged : ndarray (N,) bool
        ``error > tolerance`` after the last refinement.
    capped : ndarray (N,) bool
        The pixel's finest lattice hit the sample cap (it was not refined past it).
    tolerance : float
    passes : int
        Shading passes run (3 + the deepest split, or the per-pixel lattices run).
    samples : int
        Shading samples over all passes.
    cpu_seconds, wall_seconds : float
        What the call cost: CPU time of the process (all threads) and elapsed time.
    """

    error: np.ndarray
    spacing: np.ndarray
    unconverged: np.ndarray
    capped: np.ndarray
    tolerance: float
    passes: int = 0
    samples: int = 0
    cpu_seconds: float = 0.0
    wall_seconds: float = 0.0

    def summary(self) -> dict:
        """JSON-ready counts: pixels, unconverged, capped, rms/max error, passes, samples, cost."""
        e = self.error
        return {"pixels": int(e.size), "unconverged": int(self.unconverged.sum()), "capped": int(self.capped.sum()),
                "rms_error_estimate": float(np.sqrt(np.mean(e ** 2))) if e.size else 0.0,
                "max_error_estimate": float(e.max()) if e.size else 0.0, "tolerance": self.tolerance,
                "passes": self.passes, "samples": self.samples,
                "finest_spacing": float(self.spacing.min()) if e.size else math.nan,
                "cpu_seconds": self.cpu_seconds, "wall_seconds": self.wall_seconds}


def reference_sample(pixels, width: int, height: int, count: int | None) -> np.ndarray:
    """Which of ``pixels`` (flat indices into a ``width x height`` image) a sampled
    reference shades: those on the regular lattice of every ``s``-th column and row,
    ``s = max(1, ceil(sqrt(width height / count)))`` (at most about ``count`` lattice
    points in the frame, at least a quarter of it; the same pixels in every frame of a
    pan). ``count`` None: all of them.

    Returns a bool mask (N,).
    """
    pixels = np.asarray(pixels, dtype=np.int64)
    if count is None:
        return np.ones(pixels.shape, bool)
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise ValueError(f"count must be an integer >= 1, got {count!r}")
    step = max(1, math.ceil(math.sqrt(width * height / count)))
    return (pixels % width % step == 0) & (pixels // width % step == 0)


def capped_pixels(J, *, sigma: float, spacing: float, max_samples: int) -> np.ndarray:
    """Which pixels the reference kernel samples more coarsely than ``spacing`` (its cap rule).

    ``J (N, 2, 2)`` in level-0 texels per pixel. Wide footprints (minor-axis std
    ``sigma * l2 >= TEXEL_SUM_MIN_STD``) sum a lattice of ``pi (3 sigma)^2 |det J| / h^2``
    points, narrow ones a screen grid of ``n1 x n2`` (>= REFERENCE_MIN_SAMPLES per axis).
    """
    J = np.asarray(J, dtype=np.float64)
    if J.shape[0] == 0:
        return np.zeros(0, bool)
    fp = footprint(J, n_levels=1)
    R = WINDOW * sigma
    det = np.abs(J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0])
    wide = sigma * fp.l2 >= TEXEL_SUM_MIN_STD
    area = math.pi * R * R * det / (spacing * spacing)
    n1 = np.maximum(REFERENCE_MIN_SAMPLES, np.ceil(2.0 * R * fp.l1 / spacing) + 1)
    n2 = np.maximum(REFERENCE_MIN_SAMPLES, np.ceil(2.0 * R * fp.l2 / spacing) + 1)
    return np.where(wide, area > max_samples, n1 * n2 > max_samples)


def _mip(shading) -> MaxMip:
    """The max mip of an envmap model (a 1 x 1 placeholder under Phong, which has no gap test)."""
    if shading.mode == 0 and shading.env is not None:
        return max_mip(shading.env)
    return placeholder_mip()


def _frames_at(frames, idx):
    return tuple(np.asarray(a)[idx] for a in frames)


#: Pixels per block of the tiled kernel's work list (threads take blocks as they free up;
#: a block is the progress bar's step). Sun pixels cost 10-50x the others, so blocks are
#: small enough for both cores to end together.
BLOCK = 32


def _run_blocks(run, n: int, bar) -> None:
    """``run(lo, hi)`` over ``[0, n)`` in BLOCK-pixel blocks on ``numba.get_num_threads()``
    threads (the kernel releases the GIL), updating ``bar`` as blocks finish. Blocks write
    disjoint rows, so the thread count cannot change the result."""
    edges = list(range(0, n, BLOCK)) + [n]
    spans = [(a, b) for a, b in itertools.pairwise(edges) if b > a]
    workers = min(max(1, numba.get_num_threads()), len(spans))
    if workers <= 1:
        for a, b in spans:
            run(a, b)
            if bar is not None:
                bar.update(b - a)
        return
    with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="fourtex-bump-reference") as pool:
        futures = {pool.submit(run, a, b): b - a for a, b in spans}
        try:
            for f in as_completed(futures):
                f.result()
                if bar is not None:
                    bar.update(futures[f])
        except BaseException:
            for f in futures:
                f.cancel()
            raise


def _progress_bar(total: int, progress):
    """The reference's progress bar (pixels, with an ETA): None = on a terminal only, once
    the work has taken a second; False = never; True = always, at once."""
    if progress is False or total == 0:
        return None
    auto = progress is None
    return tqdm(total=total, desc="bump reference", unit="px", delay=1.0 if auto else 0.0, leave=False,
                file=sys.stderr, disable=None if auto else False)


class _Options(NamedTuple):
    """How `converged_reference` refines (its keyword options, checked)."""

    sigma: float
    pixel_angle: float
    bump_scale: float
    max_samples: int
    spacing: float
    tolerance: float
    refinements: int


@dataclass
class _Results:
    """The per-pixel results of `converged_reference`, filled by its tiled and per-pixel paths."""

    radiance: np.ndarray
    error: np.ndarray
    spacing: np.ndarray
    capped: np.ndarray
    samples: int = 0
    peak: int = 0
    passes: int = 0


# long: one keyword per scene key of the reference (the bump stage passes them by name); they are
# gathered and checked into _Options at once.
def converged_reference(normal_map, shading, s, t, J, frames, *, sigma: float = 0.5, pixel_angle: float = 0.0,
                        bump_scale: float = 1.0, max_samples: int = REFERENCE_MAX_SAMPLES,
                        spacing: float = REFERENCE_SPACING, tolerance: float = DEFAULT_TOLERANCE,
                        refinements: int = DEFAULT_REFINEMENTS, stats: BumpStats | None = None,
                        progress: bool | None = False):
    """The shade-averaging reference refined until successive estimates agree (module docstring).

    Its many keyword options are the scene's keys of the reference, one each (the bump
    stage passes them by name); they are gathered and checked at once into `_Options`.

    Parameters
    ----------
    normal_map, shading, s, t, J, frames, sigma, pixel_angle, bump_scale :
        As :func:`fourtex.bump.shading.shade_bump`.
    max_samples : int
        Sample cap per pixel: of every lattice (narrow footprints), of all levels together
        (tiled footprints).
    spacing : float
        The first lattice's spacing, level-0 texels, in (0, 0.5].
    tolerance : float
        > 0, linear radiance per channel.
    refinements : int
        >= 0: a tiled node is split ``2 refinements`` times at most (finest spacing along
        its axis ``spacing / 4^(1 + refinements)``); other pixels run ``2 refinements``
        lattices after the first three.
    stats : BumpStats, optional
        Counts of the *final* estimates (pixels once; samples over every pass;
        ``reference_capped``: pixels the cap stopped).
    progress : bool or None
        A progress bar with an ETA on stderr: None = on a terminal, for work over a
        second; False = never (default); True = always.

    Returns
    -------
    radiance : ndarray (N, C)
    report : ReferenceReport
    """
    if not tolerance > 0 or not math.isfinite(tolerance):
        raise ValueError(f"tolerance must be a finite number > 0, got {tolerance!r}")
    if isinstance(refinements, bool) or not isinstance(refinements, (int, np.integer)) or refinements < 0:
        raise ValueError(f"refinements must be an integer >= 0, got {refinements!r}")
    if not 0.0 < spacing <= MAX_REFERENCE_SPACING:
        raise ValueError(f"spacing must be in (0, {MAX_REFERENCE_SPACING}], got {spacing!r}")
    cpu0, wall0 = time.process_time(), time.perf_counter()
    opt = _Options(float(sigma), float(pixel_angle), float(bump_scale), int(max_samples), float(spacing),
                   float(tolerance), int(refinements))
    pix = tuple(np.ascontiguousarray(a, dtype=np.float64) for a in (s, t, J))
    n = pix[0].shape[0]
    res = _Results(np.zeros((n, shading.channels)), np.zeros(n), np.full(n, opt.spacing), np.zeros(n, bool))
    # Wide footprints whose first three levels fit the cap are tiled; the rest (narrow
    # screen grids, huge footprints) are refined per pixel.
    tiled = np.zeros(n, bool)
    if n:
        tiled = (opt.sigma * footprint(pix[2], n_levels=1).l2 >= TEXEL_SUM_MIN_STD) & \
            ~capped_pixels(pix[2], sigma=opt.sigma, spacing=opt.spacing / REFINE_FACTOR ** (BASE_LEVELS - 1),
                           max_samples=opt.max_samples)
    bar = _progress_bar(n, progress)
    try:
        handed_on = _run_tiled(normal_map, shading, pix, frames, np.flatnonzero(tiled), opt, res, bar)
        rest = np.union1d(np.flatnonzero(~tiled), handed_on)
        if rest.size:
            _per_pixel(normal_map, shading, tuple(a[rest] for a in pix), _frames_at(frames, rest), rest, opt, res)
            if bar is not None:
                bar.update(int(rest.size - handed_on.size))
    finally:
        if bar is not None:
            bar.close()
    report = ReferenceReport(res.error, res.spacing, res.error > opt.tolerance, res.capped, opt.tolerance,
                             res.passes, res.samples, time.process_time() - cpu0, time.perf_counter() - wall0)
    if stats is not None:
        stats.pixels += n
        stats.reference_samples += res.samples
        stats.reference_capped += int(res.capped.sum())
        stats.max_samples_per_pixel = max(stats.max_samples_per_pixel, res.peak)
    return res.radiance, report


def _run_tiled(normal_map, shading, pix, frames, idx, opt: _Options, res: _Results, bar) -> np.ndarray:
    """The tiled kernel on pixels ``idx`` of ``pix = (s, t, J)`` into ``res``; returns the
    pixels it handed on to the per-pixel path (no lattice point in the window: cannot
    happen for std >= 2h)."""
    if idx.size == 0:
        return idx
    s, t, J = (a[idx] for a in pix)
    fr = _Frames(*(np.ascontiguousarray(np.asarray(a, dtype=np.float64)[idx]) for a in frames),
                 np.full(idx.size, (opt.sigma * opt.pixel_angle) ** 2))
    out = new_outputs(idx.size, shading.channels)
    sh = shading.shader()
    tab = kernel_tables(normal_map.normals(opt.bump_scale), sh, _mip(shading))
    topt = TileOptions(opt.sigma, opt.spacing, opt.tolerance, 2 * opt.refinements, opt.max_samples, True,
                       float(reference_tiles.TAME))
    tp = TilePixels(s, t, J)
    _run_blocks(lambda a, b: tiled_kernel(tab, tp, fr, sh, topt, out, a, b), idx.size, bar)
    keep = out.samples > 0
    done = idx[keep]
    res.radiance[done] = out.radiance[keep]
    res.error[done] = out.error[keep]
    res.spacing[done] = opt.spacing / 4.0 / 2.0 ** out.depth[keep]
    res.capped[done] = out.capped[keep] > 0
    res.samples += int(out.samples.sum())
    res.peak = max(res.peak, int(out.samples.max()))
    res.passes = max(res.passes, BASE_LEVELS + int(out.depth.max()))
    return idx[~keep]


def _per_pixel(normal_map, shading, pix, frames, rows, opt: _Options, res: _Results) -> None:
    """Per-pixel refinement of whole lattices (narrow footprints and those capped at the
    first levels) of ``pix = (s, t, J)``, into rows ``rows`` of ``res``."""
    s, t, J = pix
    n = s.shape[0]
    kw = dict(sigma=opt.sigma, pixel_angle=opt.pixel_angle, bump_scale=opt.bump_scale)
    tolerance = opt.tolerance
    work = BumpStats()

    def shade(idx, h, cap):
        st = BumpStats()
        out = shade_bump(normal_map, "reference", shading, s[idx], t[idx], J[idx], _frames_at(frames, idx),
                         max_samples=int(cap), reference_spacing=float(h), stats=st, **kw)
        work.reference_samples += st.reference_samples
        work.max_samples_per_pixel = max(work.max_samples_per_pixel, st.max_samples_per_pixel)
        return out

    every = np.arange(n)
    h, cap = opt.spacing, opt.max_samples
    est = shade(every, h, cap)
    diffs = []
    for _ in range(2):
        h = h / REFINE_FACTOR
        new = shade(every, h, cap)
        diffs.append(np.max(np.abs(new - est), axis=1))
        est = new
    d_prev, d_last = diffs
    finest = np.full(n, h)
    # Pixels at the cap sample every step-th lattice point: a finer spacing only raises
    # the step, so they stop after the first three lattices (reported as capped).
    capped = capped_pixels(J, sigma=opt.sigma, spacing=h, max_samples=cap)
    passes = 3
    active = np.flatnonzero(((d_last > tolerance) | (d_prev > tolerance)) & ~capped)
    for _ in range(2 * opt.refinements):
        if active.size == 0:
            break
        h = h / REFINE_FACTOR
        new = shade(active, h, cap)
        d = np.max(np.abs(new - est[active]), axis=1)
        est[active] = new
        d_prev[active] = d_last[active]
        d_last[active] = d
        finest[active] = h
        passes += 1
        now_capped = capped_pixels(J[active], sigma=opt.sigma, spacing=h, max_samples=cap)
        capped[active] = now_capped
        active = active[((d > tolerance) | (d_prev[active] > tolerance)) & ~now_capped]
    res.radiance[rows], res.error[rows], res.spacing[rows], res.capped[rows] = est, np.maximum(d_prev, d_last), \
        finest, capped
    res.passes = max(res.passes, passes)
    res.samples += work.reference_samples
    res.peak = max(res.peak, work.max_samples_per_pixel)
