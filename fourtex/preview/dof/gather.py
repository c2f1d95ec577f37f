"""The single-layer baseline: a per-pixel circle-of-confusion gather over the pinhole image, as game engines ship it.

Input: the pinhole frame and its depth -- one layer, nothing behind the visible
surface. After the post-process depth of field of Jimenez (2014) and its kin
(docs/dof.md "The gather baseline"), each pixel ``p`` gathers the pixels ``q`` around it
and splits them by depth:

* **foreground** (``q`` nearer than ``p``): ``q`` scatters its light over its own disk of
  radius ``r_q = c(q) / 2``; it reaches ``p`` with a soft edge
  ``s = clamp(r_q + 0.5 - |p - q|, 0, 1)`` and a density ``1 / (pi r_q^2)``. The sum of
  densities is the foreground's coverage ``alpha`` of ``p``;
* **background** (``q`` at ``p``'s depth or farther): weighted by the same soft edge but
  with reach ``min(r_p, r_q)`` -- the depth-aware weight that keeps a blurred
  background from bleeding over a sharper pixel in front of it;
* ``out = alpha * foreground + (1 - alpha) * background`` (each a normalised average).

Radii below half a pixel count as half a pixel (a pixel covers itself). The
neighbourhood searched is the largest reach in a dilated 16 x 16 tile grid, sampled
on a grid of spacing ``max(1, R / 12)`` pixels (at most about 450 taps). What the
pinhole image hides is lost: inside an out-of-focus foreground the background
average is the foreground itself, so it does not turn see-through, and it bleeds
over sharp pixels next to it (the halo).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from fourtex._kernels.threads import for_row_blocks
from fourtex.preview.dof.coc import FOCUS_EPS

__all__ = ["gather", "TILE", "GRID"]

#: Tile side (pixels) of the search-radius grid.
TILE = 16
#: Taps per search radius: the sampling grid's spacing is ``max(1, R / GRID)``.
GRID = 12
#: A pixel covers itself: radii below this count as it (pixels).
MIN_RADIUS = 0.5


class _Frame(NamedTuple):
    """The pinhole frame the kernel reads (flat, H*W rows)."""

    img: np.ndarray
    depth: np.ndarray
    radius: np.ndarray
    reach: np.ndarray


class _Rule(NamedTuple):
    """Scalars of the gather: frame size, taps per radius, the radius floor, the in-focus radius."""

    W: int
    H: int
    grid: float
    min_r: float
    focus_r: float


@njit(cache=True, nogil=True)
def _gather_kernel(frame, rule, out, start, stop):
    img, depth, radius, reach = frame.img, frame.depth, frame.radius, frame.reach
    W, H, grid, min_r, focus_r = rule.W, rule.H, rule.grid, rule.min_r, rule.focus_r
    C = img.shape[1]
    fg = np.empty(C)
    bg = np.empty(C)
    for p in range(start, stop):
        R = reach[p]
        if R < focus_r:
            for c in range(C):
                out[p, c] = img[p, c]
            continue
        y, x = p // W, p % W
        zp = depth[p]
        rp = max(radius[p], min_r)
        h = max(1.0, R / grid)
        n = int(math.floor((R + 0.5) / h))
        for c in range(C):
            fg[c] = 0.0
            bg[c] = 0.0
        wf = 0.0
        wb = 0.0
        alpha = 0.0
        for j in range(-n, n + 1):
            for i in range(-n, n + 1):
                ox = i * h
                oy = j * h
                rho = math.sqrt(ox * ox + oy * oy)
                if rho > R + 0.5:
                    continue
                xx = int(math.floor(x + ox + 0.5))
                yy = int(math.floor(y + oy + 0.5))
                if xx < 0 or xx >= W or yy < 0 or yy >= H:
                    continue
                q = yy * W + xx
                rq = max(radius[q], min_r)
                if depth[q] < zp:
                    s = min(max(rq + 0.5 - rho, 0.0), 1.0)
                    if s > 0.0:
                        dens = h * h * s / (math.pi * rq * rq)
                        alpha += dens
                        wf += dens
                        for c in range(C):
                            fg[c] += dens * img[q, c]
                else:
                    s = min(max(min(rq, rp) + 0.5 - rho, 0.0), 1.0)
                    if s > 0.0:
                        wb += s
                        for c in range(C):
                            bg[c] += s * img[q, c]
        a = min(alpha, 1.0) if wf > 0.0 else 0.0
        for c in range(C):
            b = bg[c] / wb
            out[p, c] = b if a == 0.0 else a * (fg[c] / wf) + (1.0 - a) * b


def _reach(radius: np.ndarray, W: int, H: int) -> np.ndarray:
    """Per pixel: the largest radius of any pixel whose disk could reach it (tile grid, dilated)."""
    ty, tx = -(-H // TILE), -(-W // TILE)
    pad = np.zeros((ty * TILE, tx * TILE))
    pad[:H, :W] = radius.reshape(H, W)
    tmax = pad.reshape(ty, TILE, tx, TILE).max(axis=(1, 3))
    reach = tmax.copy()
    for (j, i), m in np.ndenumerate(tmax):
        k = int(math.ceil((m + 0.5) / TILE))
        if k == 0:
            continue
        sl = (slice(max(0, j - k), j + k + 1), slice(max(0, i - k), i + k + 1))
        reach[sl] = np.maximum(reach[sl], m)
    return np.repeat(np.repeat(reach, TILE, axis=0), TILE, axis=1)[:H, :W].ravel()


def gather(image: np.ndarray, depth: np.ndarray, coc: np.ndarray, width: int, height: int, *,
           workers: int | None = None) -> np.ndarray:
    """The gather depth of field of a pinhole frame (see the module docstring).

    Parameters
    ----------
    image : ndarray (H*W, C)
        The pinhole frame, linear light.
    depth : ndarray (H*W,)
        View depth per pixel, +inf for the background.
    coc : ndarray (H*W,)
        Circle of confusion per pixel (pixels, diameter; the sign is ignored).
    width, height : int
    workers : int, optional
        Threads; the result is the same for any number.

    Returns
    -------
    ndarray (H*W, C)
        Pixels no blur reaches (every radius below the in-focus threshold) are the
        input, bit for bit.
    """
    img = np.ascontiguousarray(image, dtype=np.float64)
    N = width * height
    if img.shape[0] != N:
        raise ValueError(f"image must have {N} rows, got {img.shape}")
    r = 0.5 * np.abs(np.asarray(coc, dtype=np.float64))
    z = np.ascontiguousarray(depth, dtype=np.float64)
    reach = _reach(r, width, height)
    out = np.empty_like(img)
    frame = _Frame(img, z, r, reach)
    rule = _Rule(int(width), int(height), float(GRID), MIN_RADIUS, 0.5 * FOCUS_EPS)

    def run(a, b):
        _gather_kernel(frame, rule, out, a, b)

    for_row_blocks(run, N, workers=workers)
    return out
