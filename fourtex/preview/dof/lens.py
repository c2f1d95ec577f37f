"""The ground truth: thin-lens ray tracing with stratified concentric-disk lens samples, and its convergence.

Every pixel sends ``samples`` rays through its centre's point on the plane of focus
from points spread over the lens (:meth:`fourtex.preview.dof.coc.Lens.ray`), each a
full ray through the scene with its own texture footprint (its exact ray
differentials), shaded by the render's own stages; the pixel is their mean. This is
Cook, Porter and Carpenter's distributed ray tracing of a thin lens (the thesis's
"blurring by ray tracing").

Lens samples are *stratified*: the unit square is cut into ``gx x gy = samples``
cells (``gx`` the largest divisor of ``samples`` not above its square root), each
cell gets one uniformly jittered point, and Shirley and Chiu's concentric map carries
the square onto the disk, keeping the cells compact. Jitter comes from a
counter-based generator keyed by ``(seed, pixel, sample)``, so a pixel's rays are
the same whatever the batch or thread count.

Convergence: the estimate over the cells of one colour of the checkerboard
(``(ix + iy)`` even: half the samples, still stratified) is compared with the full
estimate. For independent halves ``E_full - E_half = (E_b - E_a) / 2`` has exactly the
variance of ``E_full``'s error, so ``rms(E_full - E_half)`` estimates the full
estimate's RMS error (:attr:`Convergence.rms_error`).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np
from numba import njit
from tqdm import tqdm

from fourtex._kernels.rng import mix64, uniform
from fourtex._kernels.threads import for_row_blocks
from fourtex.preview.dof.coc import Lens, concentric_disk
from fourtex.preview.geometry import Camera, PackedScene, cast, hits_at

__all__ = ["Convergence", "strata", "lens_samples", "render_reference", "RAYS_PER_BATCH"]

#: Lens rays traced and shaded at a time (bounds the temporaries to a few hundred MB).
RAYS_PER_BATCH = 1 << 19


@dataclass(frozen=True)
class Convergence:
    """How far the reference is from its limit.

    Attributes
    ----------
    samples : int
        Lens rays per pixel.
    half_samples : int
        Rays in the half (checkerboard) estimate.
    rms_error : float
        ``rms(E_full - E_half)`` over pixels and channels: the estimated RMS error of
        the full estimate (linear light).
    max_error : float
        ``max |E_full - E_half|``.
    """

    samples: int
    half_samples: int
    rms_error: float
    max_error: float

    def to_json(self) -> dict:
        return {"samples": self.samples, "half_samples": self.half_samples,
                "rms_error": self.rms_error, "max_error": self.max_error}


def strata(samples: int) -> tuple[int, int]:
    """``(gx, gy)`` with ``gx * gy = samples`` and ``gx`` the largest divisor <= sqrt(samples)."""
    s = int(samples)
    if s < 1:
        raise ValueError(f"samples must be >= 1, got {samples!r}")
    gx = int(math.isqrt(s))
    while s % gx:
        gx -= 1
    return gx, s // gx


@njit(cache=True, nogil=True)
def _jitter_kernel(seed, pixels, S, gx, gy, out_u, out_v, start, stop):
    state = np.empty(1, np.uint64)
    for i in range(start, stop):
        p = pixels[i]
        for j in range(S):
            # One stream per (seed, pixel, sample): independent of batching and threads.
            state[0] = mix64(np.uint64(seed) ^ mix64(np.uint64(p) * np.uint64(S) + np.uint64(j)))
            ix = j % gx
            iy = j // gx
            out_u[i, j] = (ix + uniform(state)) / gx
            out_v[i, j] = (iy + uniform(state)) / gy


def lens_samples(pixels, samples: int, seed: int, *, workers: int | None = None):
    """Stratified lens points ``(lu, lv)`` in the unit disk, each (P, samples), and the half mask (samples,)."""
    pixels = np.ascontiguousarray(pixels, dtype=np.int64)
    gx, gy = strata(samples)
    u = np.empty((pixels.shape[0], samples))
    v = np.empty((pixels.shape[0], samples))

    def run(a, b):
        _jitter_kernel(np.uint64(int(seed) & 0xFFFFFFFFFFFFFFFF), pixels, samples, gx, gy, u, v, a, b)

    for_row_blocks(run, pixels.shape[0], workers=workers)
    j = np.arange(samples)
    half = ((j % gx) + (j // gx)) % 2 == 0
    lu, lv = concentric_disk(u, v)
    return lu, lv, half


def _lens_hits(camera: Camera, prims, packed: PackedScene, origins, dirs, workers):
    obj, face, dist = cast(packed, origins, dirs, layers=1, workers=workers)
    return hits_at(prims, origins, dirs, obj[:, 0], face[:, 0], dist[:, 0], camera.d_dX, camera.d_dY)


# long: keyword-only knobs with documented defaults (docs/dof.md) after the scene it traces.
def render_reference(camera: Camera, lens: Lens, prims, packed: PackedScene, shade, *, samples: int, seed: int,
                     channels: int, workers: int | None = None, progress: bool | None = False,
                     rays_per_batch: int = RAYS_PER_BATCH) -> tuple[np.ndarray, Convergence]:
    """The thin-lens ground truth of one frame.

    Five inputs that make the frame and six keyword options (11 parameters): grouping
    them would only rename them for the callers.

    Parameters
    ----------
    camera : Camera
    lens : Lens
    prims : sequence of primitives
    packed : PackedScene
        ``prims`` packed for the ray caster.
    shade : callable
        ``shade(hits, X, Y, origins) -> (M, C)``: composited colour of lens-ray hits
        (misses give the background).
    samples : int
        Lens rays per pixel.
    seed : int
        Lens-sample seed (``dof_seed``).
    channels : int
    workers : int, optional
        Threads for the ray caster and the jitter; the result is the same for any number.
    progress : bool or None
        A progress bar over pixels (None: on a TTY after a second).

    Returns
    -------
    image : ndarray (H*W, C)
    convergence : Convergence
    """
    W, H = camera.width, camera.height
    N = W * H
    S = int(samples)
    X, Y = camera.pixel_centers()
    full = np.zeros((N, channels))
    half_img = np.zeros((N, channels))
    per = max(1, int(rays_per_batch) // S)
    bar = None
    if progress is not False and N:
        bar = tqdm(total=N, desc="lens rays", unit="px", unit_scale=True, delay=1.0,
                   disable=None if progress is None else False, file=sys.stderr, leave=False)
    try:
        for lo in range(0, N, per):
            pix = np.arange(lo, min(N, lo + per), dtype=np.int64)
            lu, lv, half = lens_samples(pix, S, seed, workers=workers)
            L = lens.lens_point(lu, lv, camera).reshape(-1, 3)
            xs = np.repeat(X[pix], S)
            ys = np.repeat(Y[pix], S)
            origins, dirs = lens.ray(camera, xs, ys, L)
            hits = _lens_hits(camera, prims, packed, origins, dirs, workers)
            col = shade(hits, xs, ys, origins).reshape(pix.shape[0], S, channels)
            full[pix] = col.mean(axis=1)
            half_img[pix] = col[:, half].mean(axis=1)
            if bar is not None:
                bar.update(pix.shape[0])
    finally:
        if bar is not None:
            bar.close()
    d = full - half_img
    conv = Convergence(S, int(half.sum()) if N else 0, float(np.sqrt(np.mean(d * d))) if N else 0.0,
                       float(np.max(np.abs(d))) if N else 0.0)
    return full, conv
