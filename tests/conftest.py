"""Shared test helpers: deterministic textures and image files."""

import numpy as np
import pytest


def cosine_texture(h, w, kx, ky, amp=0.3, phase=0.4, dc=0.5, channels=1):
    """``dc + amp cos(2 pi (kx u / W + ky v / H) + phase)`` at texel centres u = x, v = y."""
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    t = dc + amp * np.cos(2 * np.pi * (kx * u / w + ky * v / h) + phase)
    return np.repeat(t[:, :, None], channels, axis=2)


@pytest.fixture
def rng():
    return np.random.default_rng(20081213)
