"""The spline scheme's pre-processing of one texture: parameters, base pyramid, sets (docs/spline.md).

:func:`fourtex.preprocess.pipeline.preprocess_image` calls :func:`spline_parts` after the
spectrum when ``params.scheme == "spline"``; it returns arrays only (the result type
belongs to the pipeline).
"""

from __future__ import annotations

import math
import time

import numpy as np

from fourtex.core.levels import level_sizes
from fourtex.core.params import PreprocessParams
from fourtex.formats.spline_layout import SplineBase
from fourtex.preprocess.freqsets import candidates
from fourtex.preprocess.spline import ELONGATIONS, level_gammas, spline_pyramid
from fourtex.preprocess.spline_auto import choose_parameters
from fourtex.preprocess.spline_sets import spline_sets

__all__ = ["spline_parts", "resolve_base"]


def resolve_base(params: PreprocessParams, width: int, height: int, choice: dict | None = None) -> SplineBase:
    """The :class:`SplineBase` of ``params``, with ``choice`` (what ``auto`` picked) filling its ``"auto"`` fields."""
    choice = choice or {}
    n_levels = len(level_sizes(width, height))

    def pick(name):
        v = getattr(params, name)
        return choice[name] if v == "auto" else v

    budget = pick("budget")
    return SplineBase(tuple(level_gammas(n_levels, pick("gamma0"), pick("gamma"))), float(pick("lod_shift")),
                      float(params.anisotropy), int(params.probes), ELONGATIONS,
                      math.inf if budget is None else float(budget), params.terms, dict(choice.get("report", {})))


def spline_parts(texture: np.ndarray, spectrum: np.ndarray, params: PreprocessParams, *, alpha_channel: int = -1,
                 workers: int | None = None, timings: dict | None = None):
    """Base levels (knot values), sets and resolved parameters of one texture.

    Parameters
    ----------
    texture : ndarray (H, W, C) float64
    spectrum : ndarray (H, W//2+1, C)
        Its half spectrum.
    params : PreprocessParams
        ``scheme == "spline"``.
    alpha_channel, workers : as for ``preprocess_image``.
    timings : dict, optional
        Adds seconds under ``pyramid`` and ``sets`` (the parameter choice counts as ``sets``).

    Returns
    -------
    levels : list of ndarray (H_L, W_L, C)
    sets : fourtex.formats.spline_layout.SplineSets
    base : SplineBase
    """
    timings = {} if timings is None else timings
    h, w = texture.shape[:2]
    t0 = time.perf_counter()
    cands = candidates(spectrum, w, alpha_channel=alpha_channel)
    auto = any(getattr(params, k) == "auto" for k in ("gamma0", "gamma", "lod_shift", "budget"))
    choice = choose_parameters(cands, params) if auto else None
    base = resolve_base(params, w, h, choice)
    t1 = time.perf_counter()
    levels = spline_pyramid(spectrum, w, base.gammas, values=True, workers=workers)
    t2 = time.perf_counter()
    sets = spline_sets(cands, base=base, angles=params.angles, budget=base.budget, terms=base.terms,
                       bin_floor=None if choice is None else choice["bin_floor"])
    t3 = time.perf_counter()
    timings["pyramid"] = timings.get("pyramid", 0.0) + (t2 - t1)
    timings["sets"] = timings.get("sets", 0.0) + (t1 - t0) + (t3 - t2)
    return levels, sets, base
