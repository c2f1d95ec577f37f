"""The offline pipeline on one texture in memory: spectrum → harsh pyramid → frequency sets.

:func:`preprocess_image` is pure (arrays in, arrays out) and is what a bundle on
disk stores; :mod:`fourtex.formats.bundle` adds the file edges.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fourtex.core.errors import InvalidArgument
from fourtex.core.params import PreprocessParams
from fourtex.core.registry import Registry
from fourtex.core.validate import texture_array
from fourtex.formats.spline_layout import SplineBase
from fourtex.preprocess.freqsets import FrequencySets, candidates, frequency_sets
from fourtex.preprocess.pyramid import harsh_pyramid
from fourtex.preprocess.spectrum import dft2

#: Largest accepted |texel|: bundles store float32 (largest finite 3.4e38). Coefficients
#: ``2 F_k / (W H)`` stay below twice the largest |texel| and a band-limited level below
#: it times the 2-D Lebesgue constant of the Dirichlet kernel, below ((4 / pi^2) ln N + 2)^2
#: = 58 for N <= 2^20; 2^-8 of the float32 maximum leaves room for both (and
#: fourtex.formats.bundle refuses, naming the file, any value that still overflows).
MAX_MAGNITUDE = float(np.finfo(np.float32).max) / 256

#: The pre-processing of each scheme other than the thesis's, by ``PreprocessParams.scheme``:
#: ``parts(texture, spectrum, params, *, alpha_channel, workers, timings) -> (levels, sets, base)``.
#: Imported on first use: the spline scheme's kernels need numba, which the thesis scheme's
#: pre-processing does not load (issue 21, tests/cli/test_imports.py).
SCHEME_PARTS: Registry = Registry("Fourier scheme")
SCHEME_PARTS.register_lazy("spline", "fourtex.preprocess.spline_pipeline:spline_parts")


@dataclass
class PreprocessResult:
    """Harsh pyramid and frequency sets of one texture.

    Attributes
    ----------
    levels : list of ndarray (H_L, W_L, C) float64
        The harsh MIP pyramid, level 0 first.
    sets : FrequencySets
    params : PreprocessParams
        Every parameter (``frequencies`` None means all).
    timings : dict
        Seconds spent in ``transform``, ``pyramid`` and ``sets``.
    alpha_channel : int
    spline : SplineBase or None
        The spline scheme's resolved parameters (``levels`` are then its knot values and
        ``sets`` a :class:`~fourtex.formats.spline_layout.SplineSets`; docs/spline.md).
    """

    levels: list
    sets: FrequencySets
    params: PreprocessParams
    timings: dict = field(default_factory=dict)
    alpha_channel: int = -1
    spline: SplineBase | None = None

    @property
    def width(self) -> int:
        return self.levels[0].shape[1]

    @property
    def height(self) -> int:
        return self.levels[0].shape[0]

    @property
    def channels(self) -> int:
        return self.levels[0].shape[2]


def preprocess_image(image: np.ndarray, *, params: PreprocessParams | None = None, alpha_channel: int = -1,
                     workers: int | None = None, **overrides: Any) -> PreprocessResult:
    """Pre-process a linear (premultiplied) texture in memory.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, C), real, finite
        Linear-light texels, C in 1..4.
    params : PreprocessParams, optional
        Every parameter (default: the defaults).
    alpha_channel : int
        Index of alpha (excluded from the ranking amplitude), or -1.
    workers : int, optional
        FFT threads (default all cores).
    **overrides
        Individual :class:`PreprocessParams` fields over ``params``: ``dft``,
        ``harshness``, ``fourier_from_level``, ``angles``, ``frequencies`` (n or
        "all"/None), ``rank``, ``sigma`` (docs/design.md §3-§5).

    Returns
    -------
    PreprocessResult

    Raises
    ------
    InvalidArgument
        (a :class:`~fourtex.core.errors.FourtexError` and a ``ValueError``, issue 23)
        Bad parameters, a malformed array (shape, more than 4 channels, NaN or Inf), a
        texture whose frequency sets or working set would not fit
        (:meth:`PreprocessParams.check_resources`), or texel values above
        :data:`MAX_MAGNITUDE` (float32 storage would overflow).

    Examples
    --------
    >>> import numpy as np
    >>> from fourtex import preprocess_image
    >>> result = preprocess_image(np.random.default_rng(0).random((64, 48, 3)))
    >>> len(result.levels), result.levels[0].shape, result.levels[-1].shape
    (7, (64, 48, 3), (1, 1, 3))
    """
    try:
        p = params if params is not None else PreprocessParams()
        if overrides:
            p = PreprocessParams.from_dict(p.to_dict(), **overrides)
        t = texture_array(image)
        p.check_resources(t.shape[1], t.shape[0], t.shape[2])
        if not -1 <= alpha_channel < t.shape[2]:
            raise ValueError(f"alpha_channel must be -1 or in 0..{t.shape[2] - 1}, got {alpha_channel!r}")
    except InvalidArgument:
        raise
    except (ValueError, TypeError) as e:  # the public API promises FourtexError for bad input (README)
        raise InvalidArgument(str(e)) from None
    big = float(np.max(np.abs(t)))
    if big > MAX_MAGNITUDE:
        raise InvalidArgument(f"texel values up to {big:.3g} exceed {MAX_MAGNITUDE:.3g}: the float32 pyramid "
                              f"and coefficients of the bundle could overflow (scale the texture down)")
    timings = {}
    t0 = time.perf_counter()
    spectrum = dft2(t, method=p.dft, workers=workers)
    t1 = time.perf_counter()
    timings["transform"] = t1 - t0
    if p.scheme != "thesis":
        levels, sets, base = SCHEME_PARTS.get(p.scheme)(t, spectrum, p, alpha_channel=alpha_channel,
                                                        workers=workers, timings=timings)
        return PreprocessResult(levels, sets, p, timings, alpha_channel, base)
    levels = harsh_pyramid(t, spectrum, harshness=p.harshness,
                           fourier_from_level=p.fourier_from_level, workers=workers)
    t2 = time.perf_counter()
    timings["pyramid"] = t2 - t1
    cands = candidates(spectrum, t.shape[1], alpha_channel=alpha_channel)
    del spectrum
    sets = frequency_sets(cands, frequencies=p.frequencies, angles=p.angles, rank=p.rank,
                          harshness=p.harshness, fourier_from_level=p.fourier_from_level,
                          sigma=p.sigma)
    timings["sets"] = time.perf_counter() - t2
    return PreprocessResult(levels, sets, p, timings, alpha_channel)


__all__ = ["PreprocessResult", "preprocess_image"]
