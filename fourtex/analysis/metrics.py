"""Error metrics of a render against its ground truth: RMSE, PSNR, maximum error and temporal flicker.

All in linear light, over the pixels a mask selects (every pixel without one).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["rmse", "psnr", "max_error", "flicker"]


def rmse(image, reference, *, mask=None) -> float:
    """Root-mean-square difference over all (masked) pixels and channels.

    Parameters
    ----------
    image, reference : array_like, same shape, e.g. (H, W, C)
        Linear light.
    mask : array_like of bool, optional
        Selects pixels; its shape is the leading axes of ``image`` (e.g. (H, W)).
    """
    d = _pair(image, reference, mask)
    return float(np.sqrt(np.mean(d * d)))


def psnr(image, reference, *, peak: float = 1.0, mask=None) -> float:
    """Peak signal-to-noise ratio in dB, ``20 log10(peak / rmse)``; ``inf`` when identical."""
    if not (np.isfinite(peak) and peak > 0):
        raise ValueError(f"peak must be positive and finite, got {peak!r}")
    e = rmse(image, reference, mask=mask)
    return math.inf if e == 0 else float(20.0 * np.log10(peak / e))


def max_error(image, reference, *, mask=None) -> float:
    """Largest absolute difference over all (masked) pixels and channels."""
    return float(np.max(np.abs(_pair(image, reference, mask))))


def flicker(renders, references, *, mask=None) -> float:
    """Temporal flicker of the error over a sequence of frames.

    ``d_f = renders[f] - references[f]``; the per-pixel (and per-channel) standard
    deviation over ``f`` (population, ddof 0), then the RMS over pixels and channels.
    A constant offset gives 0; an error alternating ``+e, -e`` (even frame count)
    gives ``e``.

    Parameters
    ----------
    renders, references : array_like (F, ...) same shape
        Frames along axis 0, e.g. (F, H, W, C).
    mask : array_like of bool, optional
        Shape = the axes after the frame axis it selects (e.g. (H, W)).
    """
    a = np.asarray(renders, dtype=np.float64)
    b = np.asarray(references, dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"renders and references shapes differ: {a.shape} vs {b.shape}")
    if a.ndim < 1 or a.shape[0] < 1:
        raise ValueError(f"need at least one frame along axis 0, got shape {a.shape}")
    sd = _masked(np.std(a - b, axis=0), mask, "the per-frame shape", "frames or mask")
    return float(np.sqrt(np.mean(sd * sd)))


def _pair(image, reference, mask):
    a = np.asarray(image, dtype=np.float64)
    b = np.asarray(reference, dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"image and reference shapes differ: {a.shape} vs {b.shape}")
    return _masked(a - b, mask, "the leading axes of", "image or mask")


def _masked(values: np.ndarray, mask, shape_name: str, what: str) -> np.ndarray:
    """``values[mask]`` (all of them without a mask); ValueError for a bad or empty selection."""
    if mask is not None:
        m = np.asarray(mask, dtype=bool)
        if m.shape != values.shape[: m.ndim]:
            raise ValueError(f"mask shape {m.shape} does not match {shape_name} {values.shape}")
        values = values[m]
    if values.size == 0:
        raise ValueError(f"no pixels to compare (empty {what})")
    return values
