"""The offline pipeline on one texture in memory: spectrum → harsh pyramid → frequency sets.

:func:`preprocess_image` is pure (arrays in, arrays out) and is what a bundle on
disk stores; :mod:`fourtex.bundle` adds the file edges.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from fourtex.freqsets import FrequencySets, candidates, frequency_sets
from fourtex.pyramid import harsh_pyramid, level_sizes
from fourtex.params import DEFAULTS, normalise_params
from fourtex.spectrum import dft2
from fourtex.validate import texture_array

@dataclass
class PreprocessResult:
    """Harsh pyramid and frequency sets of one texture.

    Attributes
    ----------
    levels : list of ndarray (H_L, W_L, C) float64
        The harsh MIP pyramid, level 0 first.
    sets : FrequencySets
    params : dict
        Every parameter, defaults filled in (``frequencies`` None means all).
    timings : dict
        Seconds spent in ``transform``, ``pyramid`` and ``sets``.
    alpha_channel : int
    """

    levels: list
    sets: FrequencySets
    params: dict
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


def preprocess_image(image: np.ndarray, *, alpha_channel: int = -1, workers: int | None = None,
                     **params) -> PreprocessResult:
    """Pre-process a linear (premultiplied) texture in memory.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, C), real, finite
        Linear-light texels, C in 1..4.
    alpha_channel : int
        Index of alpha (excluded from the ranking amplitude), or -1.
    workers : int, optional
        FFT threads (default all cores).
    **params
        ``dft`` ("fft" | "direct"), ``harshness`` (0, 1], ``fourier_from_level``
        (K >= 0), ``angles`` (A >= 1), ``frequencies`` (n >= 1, or "all"/None),
        ``rank`` ("footprint" | "magnitude"), ``sigma`` (pixels). See SPEC §3–5.

    Returns
    -------
    PreprocessResult
    """
    p = normalise_params(**params)
    t = texture_array(image)
    timings = {}
    t0 = time.perf_counter()
    spectrum = dft2(t, method=p["dft"], workers=workers)
    t1 = time.perf_counter()
    timings["transform"] = t1 - t0
    levels = harsh_pyramid(t, spectrum, harshness=p["harshness"],
                           fourier_from_level=p["fourier_from_level"], workers=workers)
    t2 = time.perf_counter()
    timings["pyramid"] = t2 - t1
    cands = candidates(spectrum, t.shape[1], alpha_channel=alpha_channel)
    del spectrum
    sets = frequency_sets(cands, frequencies=p["frequencies"], angles=p["angles"], rank=p["rank"],
                          harshness=p["harshness"], fourier_from_level=p["fourier_from_level"],
                          sigma=p["sigma"])
    timings["sets"] = time.perf_counter() - t2
    return PreprocessResult(levels, sets, p, timings, alpha_channel)


def memory_report(levels_shapes: list, sets_shape: tuple, channels: int) -> dict:
    """Bytes and multiples of the original (float32 storage of both; SPEC §5).

    Parameters
    ----------
    levels_shapes : list of (H_L, W_L)
    sets_shape : (rows, texels)
        Shape of the GPU frequency image (4 floats a texel).
    channels : int
    """
    base = levels_shapes[0][0] * levels_shapes[0][1] * channels * 4
    mip = sum(h * w for h, w in levels_shapes) * channels * 4
    sets = sets_shape[0] * sets_shape[1] * 4 * 4
    return {
        "original_bytes": base,
        "mip_bytes": mip,
        "sets_bytes": sets,
        "mip_multiple": mip / base,
        "sets_multiple": sets / base,
        "total_multiple": (mip + sets) / base,
    }


__all__ = ["DEFAULTS", "PreprocessResult", "normalise_params", "preprocess_image", "memory_report",
           "level_sizes"]
