"""Stage 2 — harsh Nyquist filtering and the decimated MIP pyramid (docs/design.md §4).

Level L of a ``W x H`` texture is ``W_L x H_L`` with ``W_L = max(1, W >> L)``.
It keeps only the frequencies of its band

    B_L = { k : |kx| < c W_L / 2  and  |ky| < c H_L / 2 }

(``c`` the harshness) and is sampled exactly at its own texel centres, which
sit at level-0 coordinate ``u_i = (i + 0.5) W / W_L - 0.5``. Because every band
frequency is strictly below the level's Nyquist limit, the decimation is exact:
the level is the band-limited texture itself, merely stored on a coarser grid,
and bilinear sampling of it can never alias.

Levels below ``fourier_from_level`` (K) keep their full band (c = 1); level 0 is
then the source texture bit for bit.
"""

from __future__ import annotations

import math

import numpy as np

from fourtex.core.levels import level_sizes
from fourtex.preprocess.spectrum import irfft2, rfft2

# A band edge this close to an integer frequency counts as excluding it, so that
# c * n / 2 computed in binary floating point never flips a boundary frequency.
_EDGE_EPS = 1e-9


def band_limit(n_level: int, harshness: float) -> int:
    """Largest ``|k|`` inside the band: the largest integer ``k < c * n_level / 2``."""
    if not 0.0 < harshness <= 1.0:
        raise ValueError(f"harshness must be in (0, 1], got {harshness}")
    return max(0, math.ceil(harshness * n_level / 2.0 - _EDGE_EPS) - 1)


def level_harshness(level: int, *, harshness: float, fourier_from_level: int) -> float:
    """The harshness that applies to ``level``: 1 below the hybrid level K, ``c`` from K on."""
    return 1.0 if level < fourier_from_level else harshness


def harsh_level(spectrum: np.ndarray, width: int, level_shape: tuple[int, int], *,
                harshness: float, workers: int | None = None) -> np.ndarray:
    """One decimated, band-limited level from the level-0 half spectrum.

    Parameters
    ----------
    spectrum : ndarray, shape (H, W//2+1, C), complex
        Half spectrum of the level-0 texture (:func:`fourtex.preprocess.spectrum.dft2`).
    width : int
        Level-0 width W.
    level_shape : (H_L, W_L)
    harshness : float in (0, 1]

    Returns
    -------
    ndarray, shape (H_L, W_L, C), float64
    """
    h = spectrum.shape[0]
    hl, wl = level_shape
    mx, my = band_limit(wl, harshness), band_limit(hl, harshness)
    ky = np.arange(-my, my + 1)
    kx = np.arange(0, mx + 1)
    # Phase ramp moving samples from level-0 texel centres to level-L centres:
    # u_i = i * (W / W_L) + off_x with off_x = 0.5 W / W_L - 0.5.
    off_x = 0.5 * width / wl - 0.5
    off_y = 0.5 * h / hl - 0.5
    ramp = np.exp(2j * np.pi * (ky[:, None] * (off_y / h) + kx[None, :] * (off_x / width)))
    scale = (wl * hl) / (width * h)
    g = np.zeros((hl, wl // 2 + 1, spectrum.shape[2]), dtype=np.complex128)
    g[ky % hl, : mx + 1] = spectrum[ky % h, : mx + 1] * (ramp * scale)[:, :, None]
    return irfft2(g, (hl, wl), workers=workers)


def harsh_pyramid(texture: np.ndarray, spectrum: np.ndarray, *, harshness: float = 0.8,
                  fourier_from_level: int = 1, workers: int | None = None) -> list[np.ndarray]:
    """All levels, level 0 first (docs/design.md §4).

    Parameters
    ----------
    texture : ndarray, shape (H, W, C)
        The level-0 texels (returned as level 0 when K >= 1: the same array, not a
        copy, when it is already float64).
    spectrum : ndarray, shape (H, W//2+1, C)
        Its half spectrum.
    harshness : float in (0, 1]
        ``c``; levels ``>= fourier_from_level`` keep ``|k| < c * n_L / 2``.
    fourier_from_level : int >= 0
        Hybrid level K. Levels below it keep their full band.
    """
    if fourier_from_level < 0:
        raise ValueError(f"fourier_from_level must be >= 0, got {fourier_from_level}")
    h, w = texture.shape[:2]
    levels = []
    for level, (wl, hl) in enumerate(level_sizes(w, h)):
        if level == 0 and fourier_from_level >= 1:
            # The source itself, not a copy: a 4096^2 RGB level 0 is 400 MB.
            levels.append(np.asarray(texture, dtype=np.float64))
            continue
        c = level_harshness(level, harshness=harshness, fourier_from_level=fourier_from_level)
        levels.append(harsh_level(spectrum, w, (hl, wl), harshness=c, workers=workers))
    return levels


def band_mask(kx: np.ndarray, ky: np.ndarray, level_shape: tuple[int, int], harshness: float) -> np.ndarray:
    """True where the integer frequency ``(kx, ky)`` lies inside the band of a level."""
    hl, wl = level_shape
    return (np.abs(kx) <= band_limit(wl, harshness)) & (np.abs(ky) <= band_limit(hl, harshness))


def level_spectrum_to_level0(level: np.ndarray, shape0: tuple[int, int], *,
                             workers: int | None = None) -> np.ndarray:
    """Evaluate a stored level's band-limited interpolant at every level-0 texel centre.

    Inverts :func:`harsh_level`: the level's DFT holds exactly its band
    coefficients (times the centre phase ramp), so undoing the ramp and
    zero-padding to ``shape0`` gives the band-limited texture at full resolution.
    The level's own Nyquist row/column (never part of a band) is dropped.
    """
    h, w = shape0
    hl, wl = level.shape[:2]
    g = rfft2(level, workers=workers)
    my, mx = (hl - 1) // 2, (wl - 1) // 2  # strictly below the level's Nyquist
    ky = np.arange(-my, my + 1)
    kx = np.arange(0, mx + 1)
    off_x = 0.5 * w / wl - 0.5
    off_y = 0.5 * h / hl - 0.5
    ramp = np.exp(-2j * np.pi * (ky[:, None] * (off_y / h) + kx[None, :] * (off_x / w)))
    f = np.zeros((h, w // 2 + 1, level.shape[2]), dtype=np.complex128)
    f[ky % h, : mx + 1] = g[ky % hl, : mx + 1] * (ramp * (w * h) / (wl * hl))[:, :, None]
    return irfft2(f, (h, w), workers=workers)
