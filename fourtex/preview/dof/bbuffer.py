"""The b-buffers: two Gaussian pyramids (in front of and behind the plane of focus) and their front-to-back
recombination.

Every fragment of the A-buffer (:mod:`fourtex.preview.dof.layers`) is blurred by the
disk its circle of confusion ``c`` describes, approximated by the Gaussian closest to
that disk over natural images: ``sigma = DISK_SIGMA * c / 2`` (:data:`DISK_SIGMA`). The
pyramid realises a few blurs cheaply (docs/dof.md "The b-buffers"):

* **Levels** ``L = 0 .. Lmax`` of the frame (sizes from :func:`fourtex.core.levels.level_sizes`);
  texel ``i`` of level ``L`` is centred on full-resolution pixel coordinate
  ``(i + 0.5) 2^L``. Level 0 is the frame itself: no blur.
* **Splat**: a fragment's premultiplied colour and coverage (times its share) are
  deposited into level ``L >= 1`` around its pixel with a Gaussian of 0.5 level-``L``
  texels over the 4 x 4 nearest texels (weights normalised; values divided by the
  ``4^L`` pixels a texel covers, so mass is conserved). This is the Gaussian reduction
  of the fragment to level ``L``.
* **Reconstruction**: back up the pyramid one level at a time, each finer texel taking
  the 2 x 2 nearest coarser texels with the thesis's Gaussian weights
  ``exp(-(x^2 + y^2))`` (``x, y`` in coarse texels, normalised; every coarse texel
  spreads a total weight of 4 over the finer level, so mass is conserved).
* **Level choice**: ``sigma_L^2``, the variance of splatting at level ``L`` and
  reconstructing (measured once from an impulse, averaged over sub-texel positions:
  :func:`level_variance`), grows by about 4 per level. A fragment goes to the two levels
  around its ``sigma^2`` with shares linear in variance, so their mixture has exactly
  the target variance; beyond the coarsest level it stays there (a blur larger than
  the frame). Below :data:`~fourtex.preview.dof.coc.FOCUS_EPS` it stays at level 0 untouched.
* **Items**: one b-buffer per (A-buffer layer, side of the focus, level), each
  reconstructed to full resolution. **Accumulation**: per pixel, items are added front
  to back while the occupancy (accumulated coverage) is below 1; an item that would
  overflow it adds only the share that fills it. What is left below 1 at the end
  (holes the culled or missing layers leave) is normalised away; a pixel no item
  reached shows the background.

Two orders (``order=``): ``"thesis"`` -- for each A-buffer layer in turn, its front
levels near to far (most blurred first) then its back levels near to far; ``"depth"``
-- strictly by depth: fragments binned by the pyramid interval their blur falls in
(between level ``L`` and ``L + 1``), bins near to far, layers in order within a bin, and
a fragment's two level parts together. docs/dof.md measures both; ``"depth"`` is the
default.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np
from numba import njit

from fourtex._kernels.threads import for_row_blocks
from fourtex.core.levels import level_sizes
from fourtex.preview.dof.coc import FOCUS_EPS

__all__ = ["ORDERS", "DEFAULT_ORDER", "DISK_SIGMA", "SPLAT_SIGMA", "level_variance", "level_variances", "level_shares",
           "recombine"]

ORDERS = ("depth", "thesis")
DEFAULT_ORDER = "depth"
#: Gaussian standard deviation per unit disk radius. The Gaussian of a disk's variance has
#: ``0.5``; it matches the disk's transfer function only at zero frequency and keeps too
#: much of the mid frequencies the disk removes. 0.560 minimises
#: ``int |H_disk(w) - H_gauss(w)|^2 S(w) w dw`` for a natural-image power spectrum
#: ``S ~ 1/w^2`` (``H_disk = 2 J1(R w) / (R w)``; 0.579 for ``1/w``, 0.551 for ``1/w^2.5``).
DISK_SIGMA = 0.560
#: Standard deviation of the splat kernel, in texels of the level splatted into.
SPLAT_SIGMA = 0.5


# --------------------------------------------------------------------------- 1-D operators


def _up_1d(coarse: np.ndarray, n_fine: int) -> np.ndarray:
    """One reconstruction step along the last axis (clamped edges)."""
    j = np.arange(n_fine)
    u = (j + 0.5) / 2.0
    i0 = np.floor(u - 0.5).astype(np.int64)
    d0 = u - (i0 + 0.5)
    w0, w1 = np.exp(-d0 ** 2), np.exp(-(1.0 - d0) ** 2)
    s = w0 + w1
    n = coarse.shape[-1]
    return (w0 / s) * coarse[..., np.clip(i0, 0, n - 1)] + (w1 / s) * coarse[..., np.clip(i0 + 1, 0, n - 1)]


#: Levels whose variance is measured over every sub-texel position; above, a level's
#: variance is 4x the previous one plus the constant the last reconstruction step adds
#: (``sigma_L^2 - 4 sigma_{L-1}^2`` is 1.0033 from level 4 on, constant to 1e-5).
MEASURED_LEVELS = 6


@functools.cache
def level_variance(level: int) -> float:
    """Variance (pixels^2, per axis) of splatting at ``level`` and reconstructing to level 0.

    Measured on a line far from its ends: the impulse response's variance about its
    own mean, averaged over the ``2^level`` positions of a pixel inside a level texel.
    Level 0 is the identity (0). Beyond
    :data:`MEASURED_LEVELS`, ``sigma_L^2 = 4 sigma_{L-1}^2 + (sigma_M^2 - 4 sigma_{M-1}^2)``.
    """
    level = int(level)
    if level < 0:
        raise ValueError(f"level must be >= 0, got {level}")
    if level == 0:
        return 0.0
    if level > MEASURED_LEVELS:
        step = level_variance(MEASURED_LEVELS) - 4.0 * level_variance(MEASURED_LEVELS - 1)
        return 4.0 * level_variance(level - 1) + step
    f = 1 << level
    n0 = 16 * f
    phases = np.arange(f)
    x = 8 * f + phases
    u = (x + 0.5) / f
    i0 = np.floor(u - 0.5).astype(np.int64)
    idx = i0[:, None] + np.arange(-1, 3)[None, :]
    w = np.exp(-((u[:, None] - (idx + 0.5)) ** 2) / (2 * SPLAT_SIGMA ** 2))
    w /= w.sum(axis=1, keepdims=True)
    line = np.zeros((phases.shape[0], n0 >> level))
    np.put_along_axis(line, idx, w / f, axis=1)
    for m in range(level - 1, -1, -1):
        line = _up_1d(line, n0 >> m)
    pos = np.arange(n0) + 0.5
    mass = line.sum(axis=1)
    mean = (line * pos).sum(axis=1) / mass
    var = (line * (pos[None, :] - mean[:, None]) ** 2).sum(axis=1) / mass
    return float(var.mean())


def level_variances(n_levels: int) -> np.ndarray:
    """``sigma_L^2`` for ``L = 0 .. n_levels - 1``."""
    return np.array([level_variance(m) for m in range(int(n_levels))])


def level_shares(coc, variances: np.ndarray):
    """Pyramid levels and shares of blurs ``coc`` (pixels, diameter): ``(level (N,), share (N,))``.

    A fragment goes ``1 - share`` to ``level`` and ``share`` to ``level + 1``, the
    mixture having the variance ``(DISK_SIGMA * coc / 2)^2`` of the matched Gaussian;
    ``share`` is 0 in focus and at the coarsest level.
    """
    c = np.abs(np.asarray(coc, dtype=np.float64))
    target = (0.5 * DISK_SIGMA * c) ** 2
    top = variances.shape[0] - 1
    lev = np.clip(np.searchsorted(variances, target, side="right") - 1, 0, top)
    share = np.zeros_like(target)
    inner = lev < top
    lo, hi = variances[lev[inner]], variances[lev[inner] + 1]
    share[inner] = np.clip((target[inner] - lo) / (hi - lo), 0.0, 1.0)
    focus = c < FOCUS_EPS
    lev[focus] = 0
    share[focus] = 0.0
    return lev.astype(np.int64), share


# --------------------------------------------------------------------------- kernels


class _Pyramid(NamedTuple):
    """The b-buffer level images: level sizes and every item's image, flat, at ``Items.off``."""

    lw: np.ndarray
    lh: np.ndarray
    dense: np.ndarray


class _Items(NamedTuple):
    """One b-buffer per item: its level, its image's offset in ``dense``, its parts ``[plo, phi)``, its bbox."""

    level: np.ndarray
    off: np.ndarray
    plo: np.ndarray
    phi: np.ndarray
    bbox: np.ndarray


class _Parts(NamedTuple):
    """Fragment parts in accumulation order: pixel, premultiplied colour + coverage (C + 1), level, item."""

    pixel: np.ndarray
    val: np.ndarray
    level: np.ndarray
    item: np.ndarray


class _Accum(NamedTuple):
    """Front-to-back accumulation per pixel: colour, occupancy, and the frame written from them."""

    acc: np.ndarray
    occ: np.ndarray
    out: np.ndarray


@njit(cache=True, nogil=True)
def _splat_kernel(parts, items, pyr, sigma):
    """Deposit parts (level >= 1) into their items' level images; grow each item's texel bbox."""
    pix, vals, lev, item = parts.pixel, parts.val, parts.level, parts.item
    item_off, bbox = items.off, items.bbox
    lw, lh, dense = pyr.lw, pyr.lh, pyr.dense
    W = lw[0]
    C1 = vals.shape[1]
    wx = np.empty(4)
    wy = np.empty(4)
    for q in range(pix.shape[0]):
        L = lev[q]
        f = float(1 << L)
        w_, h_ = lw[L], lh[L]
        ux = (float(pix[q] % W) + 0.5) / f
        uy = (float(pix[q] // W) + 0.5) / f
        ix0 = int(np.floor(ux - 0.5)) - 1
        iy0 = int(np.floor(uy - 0.5)) - 1
        sx = 0.0
        sy = 0.0
        for a in range(4):
            dx = ux - (ix0 + a + 0.5)
            dy = uy - (iy0 + a + 0.5)
            wx[a] = np.exp(-dx * dx / (2 * sigma * sigma))
            wy[a] = np.exp(-dy * dy / (2 * sigma * sigma))
            sx += wx[a]
            sy += wy[a]
        inv = 1.0 / (f * f)
        it = item[q]
        base = item_off[it]
        for b in range(4):
            iy = min(max(iy0 + b, 0), h_ - 1)
            for a in range(4):
                ix = min(max(ix0 + a, 0), w_ - 1)
                w = (wx[a] / sx) * (wy[b] / sy) * inv
                o = base + (iy * w_ + ix) * C1
                for c in range(C1):
                    dense[o + c] += w * vals[q, c]
                bbox[it, 0] = min(bbox[it, 0], iy)
                bbox[it, 1] = max(bbox[it, 1], iy + 1)
                bbox[it, 2] = min(bbox[it, 2], ix)
                bbox[it, 3] = max(bbox[it, 3], ix + 1)


@njit(cache=True, nogil=True)
def _up_weights(j):
    """Coarse tap index and the two normalised weights of fine index ``j``."""
    u = (j + 0.5) / 2.0
    i0 = int(np.floor(u - 0.5))
    d0 = u - (i0 + 0.5)
    w0 = np.exp(-d0 * d0)
    w1 = np.exp(-(1.0 - d0) * (1.0 - d0))
    s = w0 + w1
    return i0, w0 / s, w1 / s


@njit(cache=True, nogil=True)
def _needed(r0, r1, n_coarse):
    """Coarse rows [a, b) the fine rows [r0, r1) read."""
    a, _, _ = _up_weights(r0)
    b, _, _ = _up_weights(r1 - 1)
    return max(a, 0), min(b + 1, n_coarse - 1) + 1


@njit(cache=True, nogil=True)
def _affected(a, b, n_fine):
    """Fine rows [r0, r1) that read coarse rows [a, b) (conservative)."""
    return max(2 * a - 2, 0), min(2 * b + 2, n_fine)


# long: the compiled front-to-back loop of one pass; numba inlines no closures and a split would
# pass a dozen per-pixel locals through each call.
@njit(cache=True, nogil=True)
def _compose_kernel(items, pyr, parts, background, res, p0, p1):
    """Accumulate every item over pixels ``[p0, p1)`` front to back, then resolve ``res.out`` there.

    One loop over items with the reconstruction windows of their levels inside it, kept
    whole (over 80 lines) because its steps share nine arrays: a loop that needs many
    arrays stays in the kernel (docs/choices.md,
    "Kernel arguments: NamedTuples at the entry, plain arrays in the steps (issue 8)").
    """
    items_level, item_off, item_plo, item_phi, bbox = items.level, items.off, items.plo, items.phi, items.bbox
    lw, lh, dense = pyr.lw, pyr.lh, pyr.dense
    part_pixel, part_val = parts.pixel, parts.val
    acc, occ, out = res.acc, res.occ, res.out
    W = lw[0]
    C = background.shape[1]
    C1 = C + 1
    ya = p0 // W
    yb = (p1 - 1) // W + 1
    nl = lw.shape[0]
    r0s = np.empty(nl, np.int64)
    r1s = np.empty(nl, np.int64)
    c0s = np.empty(nl, np.int64)
    c1s = np.empty(nl, np.int64)
    for it in range(items_level.shape[0]):
        L = items_level[it]
        if L == 0:
            lo, hi = item_plo[it], item_phi[it]
            # Parts are sorted by pixel inside an item: binary search the block's start.
            a, b = lo, hi
            while a < b:
                m = (a + b) // 2
                if part_pixel[m] < p0:
                    a = m + 1
                else:
                    b = m
            q = a
            while q < hi and part_pixel[q] < p1:
                p = part_pixel[q]
                _add(acc, occ, p, part_val, q, C)
                q += 1
            continue
        if bbox[it, 1] <= bbox[it, 0]:
            continue
        # Level-0 window the item can reach, clipped to the block's rows.
        r0, r1, c0, c1 = bbox[it, 0], bbox[it, 1], bbox[it, 2], bbox[it, 3]
        for m in range(L - 1, -1, -1):
            r0, r1 = _affected(r0, r1, lh[m])
            c0, c1 = _affected(c0, c1, lw[m])
        r0 = max(r0, ya)
        r1 = min(r1, yb)
        if r1 <= r0 or c1 <= c0:
            continue
        # Rows / columns each level must provide for that window.
        r0s[0], r1s[0], c0s[0], c1s[0] = r0, r1, c0, c1
        for m in range(L):
            r0s[m + 1], r1s[m + 1] = _needed(r0s[m], r1s[m], lh[m + 1])
            c0s[m + 1], c1s[m + 1] = _needed(c0s[m], c1s[m], lw[m + 1])
        # Start from the item's own level image (a window of it), go up.
        src = np.zeros((r1s[L] - r0s[L], c1s[L] - c0s[L], C1))
        wL = lw[L]
        base = item_off[it]
        for y in range(r0s[L], r1s[L]):
            for x in range(c0s[L], c1s[L]):
                o = base + (y * wL + x) * C1
                for c in range(C1):
                    src[y - r0s[L], x - c0s[L], c] = dense[o + c]
        for m in range(L - 1, -1, -1):
            dst = np.empty((r1s[m] - r0s[m], c1s[m] - c0s[m], C1))
            sy0, sx0 = r0s[m + 1], c0s[m + 1]
            hc, wc = lh[m + 1], lw[m + 1]
            for y in range(r0s[m], r1s[m]):
                iy, wy0, wy1 = _up_weights(y)
                ya0 = min(max(iy, 0), hc - 1) - sy0
                ya1 = min(max(iy + 1, 0), hc - 1) - sy0
                for x in range(c0s[m], c1s[m]):
                    ix, wx0, wx1 = _up_weights(x)
                    xa0 = min(max(ix, 0), wc - 1) - sx0
                    xa1 = min(max(ix + 1, 0), wc - 1) - sx0
                    for c in range(C1):
                        dst[y - r0s[m], x - c0s[m], c] = (wy0 * (wx0 * src[ya0, xa0, c] + wx1 * src[ya0, xa1, c])
                                                          + wy1 * (wx0 * src[ya1, xa0, c] + wx1 * src[ya1, xa1, c]))
            src = dst
        for y in range(r0, r1):
            for x in range(c0, c1):
                p = y * W + x
                if p < p0 or p >= p1:
                    continue
                _add_dense(acc, occ, p, src, y - r0, x - c0, C)
    for p in range(p0, p1):
        o = occ[p]
        if o >= 1.0:
            for c in range(C):
                out[p, c] = acc[p, c]
        elif o > 0.0:
            for c in range(C):
                out[p, c] = acc[p, c] / o
        else:
            for c in range(C):
                out[p, c] = background[p, c]


@njit(cache=True, nogil=True)
def _add(acc, occ, p, vals, q, C):
    v = vals[q, C]
    rem = 1.0 - occ[p]
    if v <= rem:
        for c in range(C):
            acc[p, c] += vals[q, c]
        occ[p] += v
    elif v > 0.0:
        f = rem / v
        for c in range(C):
            acc[p, c] += f * vals[q, c]
        occ[p] = 1.0


@njit(cache=True, nogil=True)
def _add_dense(acc, occ, p, img, y, x, C):
    v = img[y, x, C]
    rem = 1.0 - occ[p]
    if v <= rem:
        for c in range(C):
            acc[p, c] += img[y, x, c]
        occ[p] += v
    elif v > 0.0:
        f = rem / v
        for c in range(C):
            acc[p, c] += f * img[y, x, c]
        occ[p] = 1.0


# --------------------------------------------------------------------------- recombination


def _parts(ab, var: np.ndarray, nl: int, order: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every fragment's parts at its level (weight 1 - share) and the next (share), in accumulation order.

    Returns ``(fragment index, level, weight, sort key)`` per part; parts with the same
    key share a b-buffer (an item).
    """
    top = nl - 1
    lev, share = level_shares(ab.coc, var)
    F = len(ab)
    two = share > 0
    f_idx = np.concatenate([np.arange(F), np.flatnonzero(two)])
    p_lev = np.concatenate([lev, lev[two] + 1])
    p_w = np.concatenate([1.0 - share, share[two]])
    keep = p_w > 0
    f_idx, p_lev, p_w = f_idx[keep], p_lev[keep], p_w[keep]
    side = (ab.coc[f_idx] >= 0).astype(np.int64)  # 0 in front of the focus, 1 behind
    near_to_far = np.where(side == 0, top - p_lev, p_lev)
    rank = ab.rank[f_idx].astype(np.int64)
    K = int(rank.max()) + 1 if rank.size else 1
    if order == "thesis":
        key = (rank * 2 + side) * nl + near_to_far
    else:
        # The depth bin of a part is its fragment's (the lower of its two levels): both
        # parts of a fragment stay together, before anything farther.
        bin_ntf = np.where(side == 0, top - lev[f_idx], lev[f_idx])
        key = ((side * nl + bin_ntf) * K + rank) * nl + near_to_far
    srt = np.lexsort((ab.pixel[f_idx], key))
    return f_idx[srt], p_lev[srt], p_w[srt], key[srt]


def _items(key: np.ndarray, p_lev: np.ndarray, lw: np.ndarray, lh: np.ndarray, C: int) -> tuple[_Items, int]:
    """The items (runs of equal ``key``), their levels and where their images go in the flat pyramid.

    Returns the items and the pyramid's length (level-0 items have no image: their parts
    are added to the pixels directly).
    """
    uniq, start = np.unique(key, return_index=True)
    stop = np.append(start[1:], key.shape[0])
    level = p_lev[start].astype(np.int64)
    n_items = uniq.shape[0]
    off = np.zeros(n_items, np.int64)
    sz = np.where(level > 0, lw[level] * lh[level] * (C + 1), 0)
    if n_items:
        off[1:] = np.cumsum(sz)[:-1]
    bbox = np.empty((n_items, 4), np.int64)
    bbox[:, 0] = bbox[:, 2] = np.iinfo(np.int64).max
    bbox[:, 1] = bbox[:, 3] = -1
    return _Items(level, off, start.astype(np.int64), stop.astype(np.int64), bbox), int(sz.sum())


def recombine(ab, background: np.ndarray, *, order: str = DEFAULT_ORDER,
              workers: int | None = None) -> tuple[np.ndarray, dict]:
    """The depth-of-field frame of an A-buffer: splat, reconstruct, accumulate.

    Parameters
    ----------
    ab : fourtex.preview.dof.layers.ABuffer
    background : ndarray (C,) or (H*W, C)
        Shown where no item reaches a pixel (per pixel: what a ray that escapes shows there).
    order : {"depth", "thesis"}
        Accumulation order (module docstring).
    workers : int, optional
        Threads (blocks of pixels); the result is the same for any number.

    Returns
    -------
    image : ndarray (H*W, C)
    info : dict
        ``items`` (b-buffers used), ``levels`` (pyramid levels), ``level_sigma`` (pixels).
    """
    if order not in ORDERS:
        raise ValueError(f"order must be one of {ORDERS}, got {order!r}")
    W, H = ab.width, ab.height
    N = W * H
    C = ab.color.shape[1]
    sizes = level_sizes(W, H)
    lw = np.array([s[0] for s in sizes], np.int64)
    lh = np.array([s[1] for s in sizes], np.int64)
    nl = len(sizes)
    var = level_variances(nl)
    f_idx, p_lev, p_w, key = _parts(ab, var, nl, order)
    cov = ab.coverage[f_idx] * p_w
    vals = np.empty((f_idx.shape[0], C + 1))
    vals[:, :C] = ab.color[f_idx] * cov[:, None]
    vals[:, C] = cov
    # Exactness in focus: a whole, unshared level-0 part adds colour * 1.0 = colour.
    items, size = _items(key, p_lev, lw, lh, C)
    n_items = items.level.shape[0]
    pyr = _Pyramid(lw, lh, np.zeros(size))
    item_of_part = np.repeat(np.arange(n_items), items.phi - items.plo)
    pix = np.ascontiguousarray(ab.pixel[f_idx])
    up = p_lev > 0
    if up.any():
        _splat_kernel(_Parts(pix[up], np.ascontiguousarray(vals[up]), p_lev[up], item_of_part[up]),
                      items, pyr, SPLAT_SIGMA)
    res = _Accum(np.zeros((N, C)), np.zeros(N), np.empty((N, C)))
    bg = np.ascontiguousarray(np.broadcast_to(np.asarray(background, dtype=np.float64), (N, C)))
    parts = _Parts(pix, np.ascontiguousarray(vals), p_lev, item_of_part)

    def run(a, b):
        _compose_kernel(items, pyr, parts, bg, res, a, b)

    for_row_blocks(run, N, workers=workers)
    info = {"items": int(n_items), "levels": int(nl), "level_sigma": [float(math.sqrt(v)) for v in var],
            "parts": int(f_idx.shape[0])}
    return res.out, info
