"""MIP level sizes and the level-0 blocks under each texel: one rule for every pyramid.

Level ``L`` of a ``W x H`` texture is ``max(1, W >> L) x max(1, H >> L)`` (sizes
round down, as OpenEXR's ``ROUND_DOWN`` and ``maketx`` do), for ``L = 0 .. Lmax``
where level ``Lmax`` is the first 1x1 level. The harsh pyramid, the box pyramid and
the SBM pyramid all use this rule, so their levels line up.
"""

from __future__ import annotations

import numpy as np


def level_sizes(width: int, height: int) -> list[tuple[int, int]]:
    """``[(W_0, H_0), (W_1, H_1), ...]`` down to and including the first 1x1 level.

    Parameters
    ----------
    width, height : int
        Level-0 size in texels, each >= 1.

    Raises
    ------
    ValueError
        A size below 1.
    """
    if int(width) != width or int(height) != height or width < 1 or height < 1:
        raise ValueError(f"texture size must be at least 1x1, got {width}x{height}")
    width, height = int(width), int(height)
    sizes = [(width, height)]
    while sizes[-1] != (1, 1):
        w, h = sizes[-1]
        sizes.append((max(1, w >> 1), max(1, h >> 1)))
    return sizes


def block_bounds(n: int, n_level: int) -> np.ndarray:
    """Edges ``floor(i n / n_level)``, ``i = 0 .. n_level``, of the level-0 blocks under a level's texels.

    Returns an int64 array of shape ``(n_level + 1,)``: texel ``i`` of a level of
    ``n_level`` texels owns level-0 texels ``edges[i] .. edges[i + 1] - 1``.
    """
    if not 1 <= n_level <= n:
        raise ValueError(f"need 1 <= n_level <= n, got n_level={n_level}, n={n}")
    return (np.arange(n_level + 1, dtype=np.int64) * n) // n_level
