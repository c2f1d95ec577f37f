"""The converged shade-averaging reference: refine each pixel's sample lattice until successive estimates agree.

:func:`fourtex.bump.shading.shade_bump` with ``method="reference"`` shades the
renormalised bilinear normals on one lattice of ``reference_spacing`` texels inside the
pixel's footprint (at most ``max_samples`` points). This driver calls it on pixel subsets
with finer lattices, like the bilinear texture reference (docs/ground-truths.md):

1. every pixel is shaded at the scene's spacing ``h``, at ``h / sqrt 2`` and at ``h / 2``
   (each lattice twice the samples of the last), all with the cap ``bump_max_samples``;
2. where some channel of either of the last two successive pairs differs by more than
   ``tolerance`` (linear radiance), the pixel is shaded again with the spacing divided
   by ``sqrt 2``, up to ``refinements`` more times or until its last *two* pairs agree.
   Pixels at the cap (huge footprints near the horizon, which sample every step-th
   lattice point) are not refined further -- a finer spacing would only raise their
   step; they are reported as ``capped``, and ``bump_max_samples`` raises their cap. One agreeing pair is not enough: two
   lattices can both miss a sun highlight narrower than their spacing and agree by
   chance (measured: 1.4273 and 1.4275 at 0.5 and 0.35 texel, 1.193 at 1/32). The
   disagreeing pixels are where the shading varies fastest under the footprint -- in
   practice where the environment is bright (the sun's streak on the reeds): only they
   pay for the finer lattices;
3. a pixel's result is its last estimate; its **error estimate** is the largest channel
   difference of its last two pairs of successive estimates; pixels still above ``tolerance`` are
   **unconverged** (reported, with those still at the sample cap).

No convergence order is assumed: the integrand (a sharp shading of a bilinear field) has
kinks along texel edges, so the last difference is an estimate, not a bound
(``tests/bump/test_reference_converged.py`` checks that one more halving of the spacing
moves the converged reference by less than its RMS estimate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fourtex.bump.shading import (
    REFERENCE_MAX_SAMPLES,
    REFERENCE_MIN_SAMPLES,
    REFERENCE_SPACING,
    TEXEL_SUM_MIN_STD,
    WINDOW,
    BumpStats,
    shade_bump,
)
from fourtex.sampling.footprint import footprint

__all__ = ["DEFAULT_TOLERANCE", "DEFAULT_REFINEMENTS", "REFINE_FACTOR", "ReferenceReport",
           "converged_reference", "capped_pixels"]

#: Agreement wanted between successive estimates, linear radiance per channel. The sky's
#: sun reaches ~3.6 in the sample scenes; 1e-2 is 0.3 % of it and about 1/40 of the
#: bump rows' RMSEs (0.2-0.7), so the floor it leaves cannot reorder them.
DEFAULT_TOLERANCE = 1e-2
#: Refinements after the first three lattices (spacings h, h/sqrt2, h/2, then down to
#: h / sqrt2^(2 + R)).
DEFAULT_REFINEMENTS = 5
#: Spacing divisor per step: sqrt 2 doubles the samples (as the texture reference does).
REFINE_FACTOR = math.sqrt(2.0)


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
        Shading passes run (3 + refinements that had pixels left).
    samples : int
        Shading samples over all passes.
    """

    error: np.ndarray
    spacing: np.ndarray
    unconverged: np.ndarray
    capped: np.ndarray
    tolerance: float
    passes: int = 0
    samples: int = 0

    def summary(self) -> dict:
        """JSON-ready counts: pixels, unconverged, capped, rms/max error, passes, samples."""
        e = self.error
        return {"pixels": int(e.size), "unconverged": int(self.unconverged.sum()), "capped": int(self.capped.sum()),
                "rms_error_estimate": float(np.sqrt(np.mean(e ** 2))) if e.size else 0.0,
                "max_error_estimate": float(e.max()) if e.size else 0.0, "tolerance": self.tolerance,
                "passes": self.passes, "samples": self.samples,
                "finest_spacing": float(self.spacing.min()) if e.size else math.nan}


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


def _frames_at(frames, idx):
    return tuple(np.asarray(a)[idx] for a in frames)


def converged_reference(normal_map, shading, s, t, J, frames, *, sigma: float = 0.5, pixel_angle: float = 0.0,
                        bump_scale: float = 1.0, max_samples: int = REFERENCE_MAX_SAMPLES,
                        spacing: float = REFERENCE_SPACING, tolerance: float = DEFAULT_TOLERANCE,
                        refinements: int = DEFAULT_REFINEMENTS, stats: BumpStats | None = None):
    """The shade-averaging reference refined per pixel until successive estimates agree.

    Parameters
    ----------
    normal_map, shading, s, t, J, frames, sigma, pixel_angle, bump_scale :
        As :func:`fourtex.bump.shading.shade_bump`.
    max_samples : int
        Sample cap per pixel of every lattice.
    spacing : float
        The first pass's spacing, level-0 texels, in (0, 0.5].
    tolerance : float
        > 0, linear radiance per channel.
    refinements : int
        >= 0 further passes after the first three.
    stats : BumpStats, optional
        Counts of the *final* estimates (pixels once; samples over every pass;
        ``reference_capped``: pixels whose finest lattice hit its cap).

    Returns
    -------
    radiance : ndarray (N, C)
    report : ReferenceReport
    """
    if not tolerance > 0 or not math.isfinite(tolerance):
        raise ValueError(f"tolerance must be a finite number > 0, got {tolerance!r}")
    if isinstance(refinements, bool) or not isinstance(refinements, (int, np.integer)) or refinements < 0:
        raise ValueError(f"refinements must be an integer >= 0, got {refinements!r}")
    s = np.asarray(s, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    J = np.asarray(J, dtype=np.float64)
    n = s.shape[0]
    kw = dict(sigma=sigma, pixel_angle=pixel_angle, bump_scale=bump_scale)
    work = BumpStats()

    def shade(idx, h, cap):
        st = BumpStats()
        out = shade_bump(normal_map, "reference", shading, s[idx], t[idx], J[idx], _frames_at(frames, idx),
                         max_samples=int(cap), reference_spacing=float(h), stats=st, **kw)
        work.reference_samples += st.reference_samples
        work.max_samples_per_pixel = max(work.max_samples_per_pixel, st.max_samples_per_pixel)
        return out

    every = np.arange(n)
    h, cap = float(spacing), int(max_samples)
    est = shade(every, h, cap)
    diffs = []
    for _ in range(2):
        h = h / REFINE_FACTOR
        new = shade(every, h, cap)
        diffs.append(np.max(np.abs(new - est), axis=1) if n else np.zeros(0))
        est = new
    d_prev, d_last = diffs
    finest = np.full(n, h)
    # Pixels at the cap sample every step-th lattice point: a finer spacing only raises
    # the step, so they stop after the first three lattices (reported as capped).
    capped = capped_pixels(J, sigma=sigma, spacing=h, max_samples=cap)
    passes = 3
    active = np.flatnonzero(((d_last > tolerance) | (d_prev > tolerance)) & ~capped)
    for _ in range(int(refinements)):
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
        now_capped = capped_pixels(J[active], sigma=sigma, spacing=h, max_samples=cap)
        capped[active] = now_capped
        active = active[((d > tolerance) | (d_prev[active] > tolerance)) & ~now_capped]
    err = np.maximum(d_prev, d_last)
    report = ReferenceReport(err, finest, err > tolerance, capped, float(tolerance), passes,
                             work.reference_samples)
    if stats is not None:
        stats.pixels += n
        stats.reference_samples += work.reference_samples
        stats.reference_capped += int(capped.sum())
        stats.max_samples_per_pixel = max(stats.max_samples_per_pixel, work.max_samples_per_pixel)
    return est, report
