"""The ``reference`` filter: two ground truths that report their own convergence (docs/ground-truths.md).

``reconstruction`` says what lies between the texels:

* ``"bilinear"`` (default): the bilinear reconstruction under the Gaussian pixel filter,
  integrated on a screen-space grid by :func:`fourtex.sampling.filters.reference.sample_reference`
  (what EWA and hardware filters reconstruct). Its grid error is estimated by
  refinement: every pixel is integrated with half the samples (``density / sqrt 2``, and
  half of ``max_samples`` for the pixels at the cap) and at ``density``; where the two
  differ by more than ``tolerance`` in some channel the pixel is integrated again with twice
  the samples (density times sqrt 2), up to ``refinements`` times or until its grid would
  exceed ``max_samples``. Each channel keeps the first estimate that agrees with its
  predecessor within the tolerance (else the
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

from fourtex.sampling.filters.contract import Contract, Filter, Variant
from fourtex.sampling.filters.reference import (
    BANDLIMITED_TOLERANCE,
    BILINEAR_REFINEMENTS,
    BILINEAR_TOLERANCE,
    RECONSTRUCTIONS,
    ReferenceOptions,
    SampleCapWarning,
    reference_pass,
)
from fourtex.sampling.filters.reference_bandlimited import bandlimited_pass
from fourtex.sampling.filters.registry import FILTERS

__all__ = ["REFERENCE", "RECONSTRUCTIONS", "BILINEAR_TOLERANCE", "BILINEAR_REFINEMENTS", "BANDLIMITED_TOLERANCE"]


def _run(texture, s, t, J, opts: ReferenceOptions, *, sigma: float, precision: str, ray_uv=None,
         stats: dict | None = None) -> np.ndarray:
    """Ground-truth filtered value per pixel with its error estimate (module docstring).

    ``opts`` are the :class:`~fourtex.sampling.filters.reference.ReferenceOptions`;
    ``ray_uv`` the exact mode's ray caster (bilinear); ``stats``, when given, is filled
    in place: ``pixels``, ``capped``, ``samples``, ``max_samples_per_pixel``,
    ``unconverged``, ``error`` (N,), ``max_error_estimate``, ``rms_error_estimate`` (over
    valid pixels), and per reconstruction its own counts.
    """
    st: dict = {}
    if opts.reconstruction == "bandlimited":
        out = bandlimited_pass(texture, s, t, J, sigma=sigma, tolerance=opts.bandlimited_tolerance,
                               max_grid=opts.max_grid, method=opts.method, stats=st)
        st.setdefault("samples", st.get("terms", 0))
        st.setdefault("max_samples_per_pixel", 0)
    else:
        out = _converged_bilinear(texture, s, t, J, opts, sigma=sigma, precision=precision, ray_uv=ray_uv, stats=st)
    err = st["error"]
    ok = np.isfinite(err)
    valid = np.asarray(st.get("valid", np.ones(err.shape, bool)))
    sel = err[ok & valid]
    converge = opts.converge or opts.reconstruction == "bandlimited"
    st["rms_error_estimate"] = float(np.sqrt(np.mean(sel * sel))) if sel.size else (0.0 if converge else math.nan)
    st["max_error_estimate"] = float(sel.max(initial=0.0)) if sel.size else (0.0 if converge else math.nan)
    st.pop("valid", None)
    st.pop("capped_rows", None)
    if stats is not None:
        stats.update(st)
    return out


def _converged_bilinear(texture, s, t, J, opts: ReferenceOptions, *, sigma, precision, ray_uv, stats):
    """The bilinear reference refined until successive estimates agree (module docstring)."""
    tolerance = opts.bilinear_tolerance
    density = opts.density
    cap = opts.max_samples

    def run(rows, d, cap_scale=1.0):
        st = {}
        grid = (d, max(int(cap * cap_scale), 64) if cap_scale != 1.0 else cap)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SampleCapWarning)
            if rows is None:
                res = reference_pass(texture, s, t, J, opts, sigma=sigma, precision=precision, grid=grid,
                                     ray_uv=ray_uv, stats=st)
            else:
                f = ray_uv
                if opts.exact:  # exact mode: its callback indexes this call's rows
                    f = lambda i, dx, dy, f=ray_uv, rows=rows: f(rows[i], dx, dy)  # noqa: E731
                res = reference_pass(texture, s[rows], t[rows], J[rows], opts, sigma=sigma, precision=precision,
                                     grid=grid, ray_uv=f, stats=st)
        return res, st

    cur, st0 = run(None, density)
    valid, capped = st0["valid"].copy(), st0["capped_rows"].copy()
    samples = st0["samples"]
    per_pixel_max = st0["max_samples_per_pixel"]
    misses = st0.get("misses", 0)
    err = np.full(s.shape[0], np.nan)
    if opts.converge:
        # Per channel, so that one channel's value never depends on another's: a channel
        # keeps the first estimate that agrees with its predecessor within the tolerance.
        # Half the samples everywhere: density / sqrt 2, and half the cap for capped pixels.
        coarse, stc = run(None, density / math.sqrt(2), 0.5)
        samples += stc["samples"]
        err_c = np.where(valid[:, None], np.abs(cur - coarse), 0.0)
        done = err_c <= tolerance
        active = valid & ~done.all(axis=1) & ~capped
        d = density
        for _ in range(opts.refinements):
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
            capped_now = stf["capped_rows"]
            capped[rows] |= capped_now
            active[rows] = ~done[rows].all(axis=1) & ~capped_now
        err = err_c.max(axis=1, initial=0.0)
    unconverged = int((valid & (err > tolerance)).sum()) if opts.converge else int(valid.sum())
    n_capped = int((capped & valid).sum())
    if n_capped:
        warnings.warn(f"reference: {n_capped} of {int(valid.sum())} pixels hit the cap of {cap} samples "
                      f"and were sampled more coarsely", SampleCapWarning, stacklevel=4)
    stats.update(pixels=int(valid.sum()), capped=n_capped, samples=int(samples),
                 max_samples_per_pixel=int(per_pixel_max), misses=int(misses), unconverged=unconverged,
                 error=np.where(valid, err, 0.0) if opts.converge else err, valid=valid, tolerance=tolerance)
    return cur


#: The ``reference`` filter, registered once, here: both reconstructions, converged.
REFERENCE = FILTERS.register("reference", Filter(
    "reference", _run, ReferenceOptions, hooks=("ray_uv", "stats"),
    summary="ground truth with its own error estimate: the bilinear reconstruction by refinement, "
            "or the band-limited one with a rigorous bound",
    contract=Contract(convex=True, wide="mean", centre="bilinear"),
    variants=(Variant("bandlimited", (("reconstruction", "bandlimited"),),
                      Contract(convex=False, wide="mean", centre=None, float32_bound=0.0,
                               channel_bound=2 * BANDLIMITED_TOLERANCE)),)))
