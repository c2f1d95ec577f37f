"""Argument validation shared by the pure functions: one rule for what a texture array is."""

from __future__ import annotations

import numpy as np

from fourtex.core.errors import InvalidArgument


def texture_array(image, *, name: str = "image", finite: bool = True) -> np.ndarray:
    """``image`` as float64 (H, W, C) with C in 1..4 and H, W >= 1; 2-D input gets C = 1.

    Raises
    ------
    InvalidArgument
        (a FourtexError and a ValueError) Wrong shape, empty, or (with ``finite``)
        NaN/Inf values.
    """
    t = np.asarray(image, dtype=np.float64)
    if t.ndim == 2:
        t = t[:, :, None]
    if t.ndim != 3 or not 1 <= t.shape[2] <= 4 or t.shape[0] < 1 or t.shape[1] < 1:
        raise InvalidArgument(f"{name} must have shape (H, W) or (H, W, C) with C in 1..4, got {np.shape(image)}")
    if finite and not np.all(np.isfinite(t)):
        raise InvalidArgument(f"{name} has non-finite (NaN or Inf) values")
    return t
