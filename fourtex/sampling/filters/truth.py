"""The ``reference`` filter: two ground truths that report their own convergence (docs/ground-truths.md).

``reconstruction`` says what lies between the texels:

* ``"bilinear"`` (default): the bilinear reconstruction under the Gaussian pixel filter,
  integrated on a screen-space grid by :func:`fourtex.sampling.filters.reference.sample_reference`
  (what EWA and hardware filters reconstruct). Its grid error is estimated by
  refinement: every pixel is integrated with half the samples (``density / sqrt 2``, and
  half of ``max_samples`` for the pixels at the cap) and at ``density``; where the two differ by more than ``tolerance`` in some channel the pixel
  is integrated again with twice the samples (density times sqrt 2), up to
  ``refinements`` times or until its grid would exceed ``max_samples``. Each channel keeps
  the first estimate that agrees with its predecessor within the tolerance (else the
  last), so channels stay independent; the pixel's **error estimate** is the largest,
  over channels, last difference between successive estimates (the grid error is
  erratic per pixel, bilinear kinks crossing the grid, so no convergence order is
  assumed). Pixels still above the tolerance are **unconverged**.
* ``"bandlimited"``: the trigonometric interpolant (symmetric Nyquist split) under the
  same Gaussian, :mod:`fourtex.sampling.filters.reference_bandlimited`; its error
  estimate is a rigorous bound, every pixel within ``tolerance``.

Both fill ``stats`` with ``error`` ((N,) per-pixel estimate), ``unconverged``,
``max_error_estimate`` and ``rms_error_estimate``, which ``compare`` turns into its noise
floor.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from fourtex.sampling.filters.common import check_coords
from fourtex.sampling.filters.reference import SampleCapWarning, reference_grid, sample_reference
from fourtex.sampling.filters.reference_bandlimited import DEFAULT_TOLERANCE as BANDLIMITED_TOLERANCE
from fourtex.sampling.filters.reference_bandlimited import sample_bandlimited
from fourtex.sampling.filters.registry import FILTERS

__all__ = ["sample_truth", "RECONSTRUCTIONS", "BILINEAR_TOLERANCE", "BILINEAR_REFINEMENTS",
           "BANDLIMITED_TOLERANCE"]

#: What the ground truth assumes between the texels.
RECONSTRUCTIONS = ("bilinear", "bandlimited")
#: Default per-pixel agreement of successive bilinear estimates (linear light, max over channels).
BILINEAR_TOLERANCE = 1e-3
#: Default number of sample doublings after the first pair of bilinear estimates.
BILINEAR_REFINEMENTS = 2
#: Keys of the bilinear reference that the band-limited one does not take.
_BILINEAR_ONLY = ("density", "spacing", "min_samples", "max_samples", "window", "exact", "ray_uv",
                  "chunk_samples", "refinements", "converge")


def sample_truth(texture, s, t, J, *, sigma: float = 0.5, precision: str = "float64",
                 reconstruction: str = "bilinear", tolerance: float | None = None,
                 refinements: int = BILINEAR_REFINEMENTS, converge: bool = True,
                 stats: dict | None = None, **options):
    """Ground-truth filtered value per pixel with its error estimate (module docstring).

    Parameters
    ----------
    texture, s, t, J, sigma, precision
        As every filter (:mod:`fourtex.sampling.filters.registry`).
    reconstruction : {"bilinear", "bandlimited"}
    tolerance : float, optional
        Bilinear: agreement of successive estimates (default 1e-3). Band-limited: the
        error bound (default 1e-6).
    refinements : int
        Bilinear: most sample doublings after the first pair of estimates.
    converge : bool
        Bilinear: ``False`` runs the single grid of ``density`` only (no estimate;
        ``stats['error']`` is then NaN).
    stats : dict, optional
        Filled in place: ``pixels``, ``capped``, ``samples``, ``max_samples_per_pixel``,
        ``unconverged``, ``error`` (N,), ``max_error_estimate``, ``rms_error_estimate``
        (over valid pixels), and per reconstruction its own counts.
    **options
        Bilinear: those of :func:`fourtex.sampling.filters.reference.sample_reference`
        (``density``, ``spacing``, ``min_samples``, ``max_samples``, ``window``,
        ``exact``, ``ray_uv``, ``chunk_samples``). Band-limited: ``max_grid``, ``method``.
    """
    if reconstruction not in RECONSTRUCTIONS:
        raise ValueError(f"reconstruction must be one of {RECONSTRUCTIONS}, got {reconstruction!r}")
    if tolerance is not None and not (np.isfinite(tolerance) and tolerance > 0):
        raise ValueError(f"tolerance must be a positive number, got {tolerance!r}")
    st: dict = {}
    if reconstruction == "bandlimited":
        bad = sorted(k for k in options if k in _BILINEAR_ONLY)
        if bad:
            raise ValueError(f"reference option(s) {', '.join(bad)} apply to reconstruction='bilinear' only")
        out = sample_bandlimited(texture, s, t, J, sigma=sigma, precision=precision,
                                 tolerance=BANDLIMITED_TOLERANCE if tolerance is None else tolerance,
                                 stats=st, **options)
        st.setdefault("samples", st.get("terms", 0))
        st.setdefault("max_samples_per_pixel", 0)
    else:
        out = _converged_bilinear(texture, s, t, J, sigma=sigma, precision=precision,
                                  tolerance=BILINEAR_TOLERANCE if tolerance is None else float(tolerance),
                                  refinements=refinements, converge=converge, stats=st, options=options)
    err = st["error"]
    ok = np.isfinite(err)
    valid = np.asarray(st.get("valid", np.ones(err.shape, bool)))
    sel = err[ok & valid]
    st["rms_error_estimate"] = float(np.sqrt(np.mean(sel * sel))) if sel.size else (0.0 if converge else math.nan)
    st["max_error_estimate"] = float(sel.max(initial=0.0)) if sel.size else (0.0 if converge else math.nan)
    st.pop("valid", None)
    if stats is not None:
        stats.update(st)
    return out


def _converged_bilinear(texture, s, t, J, *, sigma, precision, tolerance, refinements, converge, stats, options):
    if int(refinements) != refinements or refinements < 0:
        raise ValueError(f"refinements must be a non-negative integer, got {refinements!r}")
    density = float(options.pop("density", 1.0))
    s, t, J = check_coords(s, t, J)
    grid_keys = ("spacing", "min_samples", "max_samples", "window")
    grid_opts = {k: options[k] for k in grid_keys if k in options}
    cap = int(options.get("max_samples", 65536))
    capped_warned = 0

    def run(rows, d, cap_scale=1.0):
        nonlocal capped_warned
        st = {}
        opts0 = dict(options)
        if cap_scale != 1.0:
            opts0["max_samples"] = max(int(cap * cap_scale), 64)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SampleCapWarning)
            if rows is None:
                res = sample_reference(texture, s, t, J, sigma=sigma, precision=precision, density=d,
                                       stats=st, **opts0)
            else:
                opts = dict(options)
                if "ray_uv" in opts:  # exact mode: its callback indexes this call's rows
                    f = opts["ray_uv"]
                    opts["ray_uv"] = lambda i, dx, dy, f=f, rows=rows: f(rows[i], dx, dy)
                res = sample_reference(texture, s[rows], t[rows], J[rows], sigma=sigma, precision=precision,
                                       density=d, stats=st, **opts)
        return res, st

    cur, st0 = run(None, density)
    n1, n2, capped, *_rest, valid = reference_grid(J, sigma=sigma, density=density, **grid_opts)
    valid &= np.isfinite(s) & np.isfinite(t)
    samples = st0["samples"]
    per_pixel_max = st0["max_samples_per_pixel"]
    misses = st0.get("misses", 0)
    err = np.full(s.shape[0], np.nan)
    if converge:
        # Per channel, so that one channel's value never depends on another's: a channel
        # keeps the first estimate that agrees with its predecessor within the tolerance.
        # Half the samples everywhere: density / sqrt 2, and half the cap for capped pixels.
        coarse, stc = run(None, density / math.sqrt(2), 0.5)
        samples += stc["samples"]
        err_c = np.where(valid[:, None], np.abs(cur - coarse), 0.0)
        done = err_c <= tolerance
        active = valid & ~done.all(axis=1) & ~capped
        d = density
        for _ in range(int(refinements)):
            if not active.any():
                break
            d *= math.sqrt(2)
            rows = np.flatnonzero(active)
            fine, stf = run(rows, d)
            samples += stf["samples"]
            per_pixel_max = max(per_pixel_max, stf["max_samples_per_pixel"])
            misses += stf.get("misses", 0)
            todo = ~done[rows]
            e_new = np.abs(fine - cur[rows])
            cur[rows] = np.where(todo, fine, cur[rows])
            err_c[rows] = np.where(todo, e_new, err_c[rows])
            done[rows] |= todo & (e_new <= tolerance)
            _, _, capped_now, *_ = reference_grid(J[rows], sigma=sigma, density=d, **grid_opts)
            capped[rows] |= capped_now
            active[rows] = ~done[rows].all(axis=1) & ~capped_now
        err = err_c.max(axis=1, initial=0.0)
    unconverged = int((valid & (err > tolerance)).sum()) if converge else int(valid.sum())
    n_capped = int((capped & valid).sum())
    if n_capped:
        capped_warned = n_capped
        warnings.warn(f"reference: {n_capped} of {int(valid.sum())} pixels hit the cap of {cap} samples "
                      f"and were sampled more coarsely", SampleCapWarning, stacklevel=3)
    stats.update(pixels=int(valid.sum()), capped=n_capped, samples=int(samples),
                 max_samples_per_pixel=int(per_pixel_max), misses=int(misses), unconverged=unconverged,
                 error=np.where(valid, err, 0.0) if converge else err, valid=valid, tolerance=tolerance)
    return cur


FILTERS.register("reference", sample_truth, replace=True)
