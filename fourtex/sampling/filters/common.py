"""What every filter shares: argument checks and the packed pyramid the kernels read.

Pyramids are handed to the numba kernels packed into one contiguous array
(:class:`PackedLevels`): level ``L`` occupies rows ``offsets[L] : offsets[L+1]``
of ``data`` in row-major texel order. Packing is cached on the texture per dtype
(:meth:`fourtex.sampling.texture.Texture.derived`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from fourtex.core.constants import PRECISIONS


class PackedLevels(NamedTuple):
    """A pyramid flattened for numba kernels.

    data : (P, C) float32/float64, all levels' texels, row-major per level.
    offsets : (n_levels + 1,) int64, first row of each level in ``data``.
    widths, heights : (n_levels,) int64, level sizes.
    """

    data: np.ndarray
    offsets: np.ndarray
    widths: np.ndarray
    heights: np.ndarray


def check_precision(precision) -> type:
    """The numpy dtype for ``precision`` ("float64" or "float32"), else ValueError."""
    try:
        return PRECISIONS[precision]
    except (KeyError, TypeError):
        raise ValueError(f"precision must be 'float64' or 'float32', got {precision!r}") from None


def check_coords(s, t, J=None):
    """Validate s, t (N,) and optionally J (N, 2, 2); return float64 arrays (ValueError on bad shapes)."""
    s = np.asarray(s, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    if s.ndim != 1 or t.shape != s.shape:
        raise ValueError(f"s and t must be 1-D arrays of equal length, got {s.shape} and {t.shape}")
    if J is None:
        return s, t
    J = np.asarray(J, dtype=np.float64)
    if J.shape != (s.shape[0], 2, 2):
        raise ValueError(f"J must have shape ({s.shape[0]}, 2, 2), got {J.shape}")
    return s, t, J


def pack_levels(levels, dtype=np.float64, lanes=None) -> PackedLevels:
    """Flatten a list of (H_L, W_L, C) levels into a :class:`PackedLevels`.

    ``lanes`` (>= C), if given, pads the channel axis with zeros to that width: ``data``
    is then (P, lanes), one texel per SIMD vector for kernels that compute all lanes.
    """
    if not levels:
        raise ValueError("pack_levels needs at least one level")
    C = levels[0].shape[2]
    if lanes is not None and lanes < C:
        raise ValueError(f"lanes must be >= the {C} channels, got {lanes}")
    sizes = [lv.shape[0] * lv.shape[1] for lv in levels]
    offsets = np.zeros(len(levels) + 1, dtype=np.int64)
    offsets[1:] = np.cumsum(sizes)
    data = np.zeros((int(offsets[-1]), C if lanes is None else lanes), dtype=dtype)
    for L, lv in enumerate(levels):
        if lv.ndim != 3 or lv.shape[2] != C:
            raise ValueError(f"level {L} has shape {lv.shape}, expected (h, w, {C})")
        data[offsets[L]:offsets[L + 1], :C] = lv.reshape(-1, C)
    widths = np.array([lv.shape[1] for lv in levels], dtype=np.int64)
    heights = np.array([lv.shape[0] for lv in levels], dtype=np.int64)
    return PackedLevels(data, offsets, widths, heights)


def packed_levels(texture, dtype=np.float64, lanes=None) -> PackedLevels:
    """The texture's box pyramid packed in ``dtype`` (channels padded to ``lanes``, see
    :func:`pack_levels`), cached on the texture."""
    return texture.derived(("packed-box", np.dtype(dtype).str, lanes),
                           lambda: pack_levels(texture.box_levels(), dtype, lanes))


def check_sigma(sigma) -> float:
    """``sigma`` as a positive finite float (pixels), else ValueError."""
    try:
        value = float(sigma)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"sigma must be a positive finite number of pixels, got {sigma!r}") from None
    if isinstance(sigma, (bool, np.bool_)) or not (np.isfinite(value) and value > 0):
        raise ValueError(f"sigma must be a positive finite number of pixels, got {sigma!r}")
    return value
