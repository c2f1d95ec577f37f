"""The offline pipeline on one texture in memory: spectrum → harsh pyramid → frequency sets.

:func:`preprocess_image` is pure (arrays in, arrays out) and is what a bundle on
disk stores; :mod:`fourtex.formats.bundle` adds the file edges.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from fourtex.core.params import PreprocessParams
from fourtex.core.validate import texture_array
from fourtex.preprocess.freqsets import FrequencySets, candidates, frequency_sets
from fourtex.preprocess.pyramid import harsh_pyramid
from fourtex.preprocess.spectrum import dft2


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
    """

    levels: list
    sets: FrequencySets
    params: PreprocessParams
    timings: dict = field(default_factory=dict)
    alpha_channel: int = -1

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
                     workers: int | None = None, **overrides) -> PreprocessResult:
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
    """
    p = params if params is not None else PreprocessParams()
    if overrides:
        p = PreprocessParams.from_dict(p.to_dict(), **overrides)
    t = texture_array(image)
    timings = {}
    t0 = time.perf_counter()
    spectrum = dft2(t, method=p.dft, workers=workers)
    t1 = time.perf_counter()
    timings["transform"] = t1 - t0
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
