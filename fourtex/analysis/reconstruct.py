"""Rebuild a texture from one MIP level plus that level's stored frequencies.

The proof that the decomposition is lossless: level L's band-limited content,
evaluated at the level-0 texel centres, plus every stored frequency of level
L's bins (all angle sectors and sub-levels, each frequency once, unsuppressed)
gives back the source when the bundle was made with ``frequencies="all"``.

For the spline scheme (docs/spline.md §1) the level holds each band frequency times its
prefilter response ``R_L(k)``; dividing by it (where ``R_L >= MIN_RESPONSE``) recovers
the source's band, and the stored entries of L's bins supply the rest. Lossless with
``terms="all", budget="all"``.
"""

from __future__ import annotations

import numpy as np
import scipy.fft

from fourtex.preprocess.pyramid import level_spectrum_to_level0
from fourtex.preprocess.spline import band_image, response_tables, spline_coefficients

#: Smallest prefilter response a spline level's band is divided by: below it float32 storage
#: of the level (relative error 6e-8) would be amplified past 6e-5, so such frequencies come
#: from the stored entries, or are missing.
MIN_RESPONSE = 1e-3


def level_frequencies(sets, level: int):
    """The union (no duplicates) of the stored frequencies of a level's bins (either scheme's sets).

    Returns
    -------
    kx, ky : ndarray (M,) int64
    coef : ndarray (M, C) complex128
    """
    rows = [r for r, (_, L, _) in enumerate(sets.bins) if L == level]
    nch = sets.coef.shape[-1]
    if not rows:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, nch), complex)
    packed = sets.kx.ndim == 1  # the spline scheme's entries, bin after bin
    offsets = sets.offsets if packed else None
    kx, ky, coef = [], [], []
    for r in rows:
        n = int(sets.count[r])
        part = slice(offsets[r], offsets[r] + n) if packed else (r, slice(0, n))
        kx.append(sets.kx[part])
        ky.append(sets.ky[part])
        coef.append(sets.coef[part])
    kx, ky, coef = np.concatenate(kx), np.concatenate(ky), np.concatenate(coef)
    key = (ky - ky.min()) * (int(kx.max() - kx.min()) + 1) + (kx - kx.min()) if kx.size else kx
    _, first = np.unique(key, return_index=True)
    return kx[first], ky[first], coef[first]


def terms_to_image(kx, ky, coef, width: int, height: int) -> np.ndarray:
    """Sum of real cosine terms ``Re(c) cos(phi) - Im(c) sin(phi)`` at every level-0 texel centre.

    Placed into a half spectrum and inverted, so the cost is one FFT whatever
    the number of terms. Returns (H, W, C) float64.
    """
    nch = coef.shape[1]
    full = np.zeros((height, width, nch), dtype=np.complex128)
    jx, iy = np.mod(kx, width), np.mod(ky, height)
    jx_m, iy_m = np.mod(-kx, width), np.mod(-ky, height)
    # Re(c e^{i phi}) = (c e^{i phi} + conj(c) e^{-i phi}) / 2: half of c*WH at k and
    # its conjugate at -k. A self-conjugate frequency is its own partner (both halves
    # land in one cell: Re(c) WH), and the two halves of a split Nyquist frequency
    # (docs/ground-truths.md) land in the same cells as each other, so they add.
    f = coef * (0.5 * width * height)
    np.add.at(full, (iy, jx), f)
    np.add.at(full, (iy_m, jx_m), np.conj(f))
    return scipy.fft.ifft2(full, axes=(0, 1), workers=-1).real


def reconstruct(data, level: int) -> np.ndarray:
    """Level ``level`` of a bundle / in-memory result plus its frequencies, at full resolution.

    Parameters
    ----------
    data : Bundle or PreprocessResult
    level : int

    Returns
    -------
    ndarray (H, W, C) float64
    """
    levels = data.levels
    if not 0 <= level < len(levels):
        raise ValueError(f"level must be in 0..{len(levels) - 1}, got {level}")
    h, w = levels[0].shape[:2]
    if getattr(data, "spline", None) is not None:
        return _reconstruct_spline(data, level)
    base = level_spectrum_to_level0(levels[level], (h, w)) if level > 0 else np.array(levels[0])
    kx, ky, coef = level_frequencies(data.sets, level)
    if kx.size == 0:
        return base
    return base + terms_to_image(kx, ky, coef, w, h)


def _reconstruct_spline(data, level: int) -> np.ndarray:
    """A spline level's band divided by its response, plus the stored entries it lacks (module docstring)."""
    h, w = data.levels[0].shape[:2]
    rx, ry = response_tables(w, h, data.spline.gammas)
    resp = ry[level][:, None] * rx[level][None, :]  # (H, W), indexed [ky mod H, kx mod W]
    band = np.fft.fft2(band_image(spline_coefficients(data.levels[level]), (h, w)), axes=(0, 1))
    ok = resp >= MIN_RESPONSE
    spec = np.where(ok[:, :, None], band / np.where(ok, resp, 1.0)[:, :, None], 0.0)
    image = np.fft.ifft2(spec, axes=(0, 1)).real
    kx, ky, coef = level_frequencies(data.sets, level)
    missing = ~ok[np.mod(ky, h), np.mod(kx, w)]
    if np.any(missing):
        image += terms_to_image(kx[missing], ky[missing], coef[missing], w, h)
    return image
