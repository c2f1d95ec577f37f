"""The conventional box-filtered MIP pyramid, as OpenImageIO's ``maketx`` builds it.

``maketx`` (default ``--filter box``, OpenImageIO 3.x ``maketexture.cpp``) makes each
level from the previous one, with level sizes ``max(1, n // 2)``:

* when both sizes of the source level are even, each texel is the mean of its 2x2
  block (the "2-pass" fast path);
* otherwise (any odd size, including 1) it resamples *bilinearly* at the new texel
  centres: destination texel ``i`` of ``n_out`` reads the source at continuous texel
  coordinate ``x = (i + 0.5) * n_in / n_out - 0.5`` with the taps ``floor(x)`` and
  ``floor(x) + 1`` **clamped** to the edge (not wrapped), even for periodic textures.

For an exact 2:1 axis the bilinear formula reduces to the pair mean, so the two
cases agree wherever they overlap. This module reproduces that in float64; the test
suite checks it against ``maketx -d float`` output level by level.
"""

from __future__ import annotations

import numpy as np

from fourtex.core.levels import level_sizes

__all__ = ["box_pyramid", "level_variances"]


def _resample_axis(a: np.ndarray, axis: int, n_out: int) -> np.ndarray:
    """Bilinear resample along one axis at the new texel centres, edge-clamped."""
    n_in = a.shape[axis]
    if n_in == n_out:
        return a
    x = (np.arange(n_out) + 0.5) * (n_in / n_out) - 0.5
    i0 = np.floor(x).astype(np.int64)
    f = x - i0
    i1 = np.clip(i0 + 1, 0, n_in - 1)
    i0 = np.clip(i0, 0, n_in - 1)
    shape = [1] * a.ndim
    shape[axis] = n_out
    f = f.reshape(shape)
    return np.take(a, i0, axis=axis) * (1.0 - f) + np.take(a, i1, axis=axis) * f


def box_pyramid(pixels) -> list[np.ndarray]:
    """Box-filtered MIP pyramid of an image, level 0 first, ending at 1x1.

    Parameters
    ----------
    pixels : array_like, shape (H, W, C) (or (H, W))
        Level 0, linear light; any size >= 1x1, any number of channels.

    Returns
    -------
    list of ndarray, each (H_L, W_L, C) float64
        ``H_L = max(1, H >> L)``, ``W_L = max(1, W >> L)``; level 0 is a float64
        copy of the input. Same values as ``maketx`` (default box filter) computes,
        up to its float32 rounding.
    """
    p = np.asarray(pixels, dtype=np.float64)
    if p.ndim == 2:
        p = p[:, :, None]
    if p.ndim != 3 or p.shape[0] < 1 or p.shape[1] < 1:
        raise ValueError(f"pixels must have shape (H, W, C), got {np.shape(pixels)}")
    levels = [p.copy()]
    cur = levels[0]
    while cur.shape[0] > 1 or cur.shape[1] > 1:
        h_in, w_in = cur.shape[:2]
        h, w = max(1, h_in // 2), max(1, w_in // 2)
        if h_in % 2 == 0 and w_in % 2 == 0:
            nxt = 0.25 * ((cur[0::2, 0::2] + cur[1::2, 0::2]) + (cur[0::2, 1::2] + cur[1::2, 1::2]))
        else:
            nxt = _resample_axis(_resample_axis(cur, 1, w), 0, h)
        levels.append(nxt)
        cur = nxt
    return levels


def _step_variance(n_in: int, n_out: int) -> float:
    """Mean variance, in source texels^2, that one maketx step adds along one axis.

    2:1 (box or exact-midpoint bilinear): 1/4. Unchanged size: 0. Otherwise the
    bilinear resample at fraction f adds f (1 - f); averaged over the output texels
    (edge clamping ignored).
    """
    if n_in == n_out:
        return 0.0
    if n_in == 2 * n_out:
        return 0.25
    x = (np.arange(n_out) + 0.5) * (n_in / n_out) - 0.5
    f = x - np.floor(x)
    return float(np.mean(f * (1.0 - f)))


def level_variances(width: int, height: int) -> np.ndarray:
    """Per-axis blur of each pyramid level relative to level 0, in level-0 texels^2.

    Returns an (n_levels, 2) array ``[var_x, var_y]``: the variance of the (mean)
    filter that :func:`box_pyramid` applied to make level L from level 0; row 0 is
    zero and a power-of-two side gives ``(4**L - 1)/12``. Samplers use it to match
    the total blur across levels (see ``fourtex.sampling.filters.ewa``).
    """
    sizes = level_sizes(width, height)
    var = np.zeros((len(sizes), 2))
    for L in range(1, len(sizes)):
        (w0, h0), (w1, h1) = sizes[L - 1], sizes[L]
        if w0 % 2 == 0 and h0 % 2 == 0:  # maketx's 2x2 box path
            step = (0.25, 0.25)
        else:
            step = (_step_variance(w0, w1), _step_variance(h0, h1))
        ax, ay = width / w0, height / h0  # source texel size in level-0 texels
        var[L] = var[L - 1] + (step[0] * ax * ax, step[1] * ay * ay)
    return var
