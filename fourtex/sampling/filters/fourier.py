"""``fourier`` filter: harsh pyramid plus frequency terms with exact suppression (docs/design.md §7).

A pixel's value is the trilinear lookup of the *harsh* pyramid (alias-free by
construction) plus, blended by ``frac(LOD)``, the stored frequency terms of bins
``(a, floor(LOD), sub)`` and ``(a, floor(LOD) + 1, sub')``, each term multiplied by
its own Gaussian response for the pixel's exact Jacobian,

    S_k = exp(-(sigma^2 / 2) |J^T omega_k|^2)

(docs/design.md §2). Phases are computed from coordinates first wrapped into
``[0, W) x [0, H)`` in float64, so a texture tiled out to coordinates of 1e6 keeps
full precision (the thesis lost it to GPU sin/cos).

Level choice uses the footprint of ``2 sigma J`` (``log2`` of the major axis at
the default ``sigma = 0.5``, as docs/design.md §6 defines it), the same rule as
``trilinear``, so a wider pixel filter reads blurrier levels and the bins keep
meaning what their representative footprints assumed.

``band="exact"`` replaces the trilinear MIP part by the level's own band
frequencies, suppressed exactly: with a bundle made with ``frequencies="all"``
the filter then *is* the analytic all-frequency sum of docs/design.md §2, which the tests
use to prove the pieces fit together. It costs O(band size) per pixel: a
verification mode, not a renderer.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from fourtex.preprocess.freqsets import candidates
from fourtex.preprocess.pyramid import level_spectrum_to_level0
from fourtex.preprocess.spectrum import dft2
from fourtex.sampling.filters.common import check_coords, check_precision, check_sigma, pack_levels
from fourtex.sampling.filters.registry import FILTERS
from fourtex.sampling.filters.trilinear import trilinear_kernel
from fourtex.sampling.footprint import bounded_columns, footprint, wrap_unit

__all__ = ["sample_fourier", "band_terms", "fourier_data"]

_PREPROCESS_KEYS = ("harshness", "fourier_from_level", "angles", "rank", "dft")


def fourier_data(texture, options: dict):
    """The bundle or in-memory pre-processing a ``fourier`` call with ``options`` uses.

    Pops the pre-processing options (``harshness``, ``fourier_from_level``, ``angles``,
    ``rank``, ``dft``, ``stored``) from ``options``; the GL filter shares this rule.

    With no pre-processing options, the texture's bundle (if any) or the defaults
    with every frequency stored up to 256 per bin (``frequencies`` then chooses how
    many of them a pixel uses).
    """
    params = {k: options.pop(k) for k in list(options) if k in _PREPROCESS_KEYS}
    stored = options.pop("stored", None)
    if texture.bundle is not None and not params and stored is None:
        return texture.bundle
    params["frequencies"] = stored if stored is not None else 256
    return texture.fourier(**params)


def _packed_harsh(texture, data, dtype):
    cache = texture.__dict__.setdefault("_fourtex_packed_harsh", {})
    key = (id(data), np.dtype(dtype).str)
    if key not in cache:
        cache[key] = (data, pack_levels(data.levels, dtype))
    return cache[key][1]


def _packed_sets(texture, data, dtype):
    """Per-bin arrays for the kernel, cached: omega (B, n, 2) and coef re/im (B, n, C)."""
    cache = texture.__dict__.setdefault("_fourtex_packed_sets", {})
    key = (id(data), np.dtype(dtype).str)
    if key not in cache:
        sets = data.sets
        w, h = sets.width, sets.height
        nb, cap = sets.kx.shape
        omega = np.zeros((nb, cap, 2), dtype=dtype)
        omega[:, :, 0] = 2.0 * np.pi * sets.kx / w
        omega[:, :, 1] = 2.0 * np.pi * sets.ky / h
        re = np.ascontiguousarray(sets.coef.real, dtype=dtype)
        im = np.ascontiguousarray(sets.coef.imag, dtype=dtype)
        n_levels = len(data.levels)
        angles = data.params.angles
        rows = -np.ones((angles, n_levels, n_levels), dtype=np.int64)
        for r, (a, L, S) in enumerate(sets.bins):
            rows[a, L, S] = r
        cache[key] = (data, (omega, re, im, sets.count.astype(np.int64), rows))
    return cache[key][1]


def band_terms(data, level: int):
    """The band of a stored level as real cosine terms at level-0 frequencies.

    Returns ``kx, ky`` (M,) and ``coef`` (M, C) complex: exactly what the level
    holds (its DFT with the texel-centre phase ramp undone), so that
    ``sum Re(coef e^{i phi})`` at level-0 coordinates is the level's band-limited
    interpolant.
    """
    h, w = data.levels[0].shape[:2]
    band = level_spectrum_to_level0(data.levels[level], (h, w)) if level > 0 else data.levels[0]
    c = candidates(dft2(band), w)
    keep = np.flatnonzero(c.amp > 0)
    return c.kx[keep], c.ky[keep], c.coef(keep)


def sample_fourier(texture, s, t, J, *, sigma: float = 0.5, precision: str = "float64",
                   frequencies: int | None = None, band: str = "trilinear", **options):
    """Fourier texture filtering of ``texture`` at (s, t) for footprints J.

    Parameters
    ----------
    texture : fourtex.sampling.texture.Texture
        Its bundle is used when it has one and no pre-processing option is given;
        otherwise it is pre-processed in memory (cached) with the options below.
    s, t : array_like (N,)
        Normalised coordinates, any real value (wrapped periodically).
    J : array_like (N, 2, 2)
        Jacobians d(u, v)/d(X, Y), level-0 texels per pixel.
    sigma : float
        Gaussian pixel filter, pixels.
    precision : {"float64", "float32"}
        Kernel arithmetic (phases are always wrapped in float64 first).
    frequencies : int, optional
        Terms used from each set (its best ones); default all stored.
    band : {"trilinear", "exact"}
        How the MIP part is evaluated (see module docstring).
    **options
        Pre-processing parameters for the in-memory path: ``harshness``,
        ``fourier_from_level``, ``angles``, ``rank``, ``dft``, and ``stored``
        (frequencies stored per bin, default 256).

    Returns
    -------
    ndarray (N, C) float64
        Rows with non-finite s, t or J are 0.
    """
    dtype = check_precision(precision)
    sigma = check_sigma(sigma)
    if band not in ("trilinear", "exact"):
        raise ValueError(f"band must be 'trilinear' or 'exact', got {band!r}")
    if frequencies is not None and (int(frequencies) != frequencies or frequencies < 0):
        raise ValueError(f"frequencies must be a non-negative integer, got {frequencies!r}")
    s, t, J = check_coords(s, t, J)
    opts = dict(options)
    data = fourier_data(texture, opts)
    if opts:
        raise ValueError(f"unknown fourier option(s): {', '.join(sorted(opts))}")
    n_levels = len(data.levels)
    angles = data.params.angles
    K = data.params.fourier_from_level
    fp = footprint(J * (2.0 * sigma), n_levels=n_levels, n_angles=angles)
    ok = fp.valid & np.isfinite(s) & np.isfinite(t)
    lod = np.where(ok, fp.lod, 0.0)
    # The sub-level of each of the two levels: floor(clamp(log2 l2, 0, L)).
    sub_raw = np.log2(fp.l2)
    L0 = np.floor(lod).astype(np.int64)
    L1 = np.minimum(L0 + 1, n_levels - 1)
    S0 = np.clip(np.floor(sub_raw), 0, L0).astype(np.int64)
    S1 = np.clip(np.floor(sub_raw), 0, L1).astype(np.int64)
    frac = lod - L0
    sw = np.where(ok, wrap_unit(s), 0.0)
    tw = np.where(ok, wrap_unit(t), 0.0)
    h, w = data.levels[0].shape[:2]
    # Level-0 texel coordinates wrapped into [0, W) x [0, H), float64.
    u = np.mod(sw * w - 0.5, w)
    v = np.mod(tw * h - 0.5, h)
    nch = data.levels[0].shape[2]
    out = np.zeros((s.shape[0], nch), dtype=dtype)
    if band == "trilinear":
        packed = _packed_harsh(texture, data, dtype)
        fsizes = np.zeros((n_levels, 4), dtype=dtype)
        fsizes[:, 0] = packed.widths
        fsizes[:, 1] = packed.heights
        fsizes[:, 2] = 0.5
        fsizes[:, 3] = 1.0
        trilinear_kernel(packed.data, packed.offsets, packed.widths, packed.heights, fsizes,
                          sw.astype(dtype), tw.astype(dtype), lod.astype(dtype), ok, out)
    else:
        _exact_band(data, out, u, v, J, sigma, L0, L1, frac, ok, dtype)
    omega, re, im, count, rows = _packed_sets(texture, data, dtype)
    n_use = count.max(initial=0) if frequencies is None else int(frequencies)
    if rows.size and omega.shape[1] and n_use > 0:
        _terms_kernel(omega, re, im, count, rows, min(n_use, omega.shape[1]), fp.sector, L0, L1, S0, S1,
                      frac.astype(dtype), u.astype(dtype), v.astype(dtype), _kernel_jacobian(J, dtype),
                      dtype(0.5 * sigma * sigma), K, ok, out)
    return out.astype(np.float64)


def _kernel_jacobian(J, dtype):
    """J in the kernel dtype, its columns bounded so that ``J^T omega`` never overflows into ``inf - inf``.

    A column with an entry above ``JACOBIAN_CLAMP`` is scaled by a power of two
    (:func:`fourtex.sampling.footprint.bounded_columns`): such a footprint already
    suppresses every term whose ``omega`` is not orthogonal to the column to exactly 0
    (``S_k = exp(-(sigma^2/2)(1e37 * 2 pi / 65536)^2)`` underflows), and the scaling keeps
    the orthogonal ones orthogonal, so no value changes; without it a float32 cast of
    3.4e38 becomes ``inf`` and ``0 * inf`` or ``inf - inf`` give NaN. (Clipping each entry
    instead changed a column's direction: float32 values off by 0.08 at ``(1e39, 2e39)``.)
    """
    lim = JACOBIAN_CLAMP[np.dtype(dtype).str]
    return bounded_columns(J, lim).astype(dtype)


#: Largest |J| entry the terms kernel sees, per dtype: max / 16 (two products of at most
#: clamp * pi each stay finite; their squares may overflow to inf, which exp(-inf) = 0 handles).
JACOBIAN_CLAMP = {np.dtype(np.float32).str: float(np.finfo(np.float32).max) / 16,
                  np.dtype(np.float64).str: float(np.finfo(np.float64).max) / 16}


def _exact_band(data, out, u, v, J, sigma, L0, L1, frac, ok, dtype):
    """MIP part as exact suppressed band terms (verification mode; see module doc)."""
    h, w = data.levels[0].shape[:2]
    for level in np.unique(np.concatenate([L0[ok], L1[ok]])):
        kx, ky, coef = band_terms(data, int(level))
        wgt = np.where(L0 == level, 1.0 - frac, 0.0) + np.where((L1 == level) & (frac > 0), frac, 0.0)
        sel = np.flatnonzero(ok & (wgt > 0))
        if sel.size == 0 or kx.size == 0:
            continue
        ox, oy = 2 * np.pi * kx / w, 2 * np.pi * ky / h
        for chunk in np.array_split(sel, max(1, sel.size * kx.size // 4_000_000)):
            jt0 = J[chunk, 0, 0, None] * ox + J[chunk, 1, 0, None] * oy
            jt1 = J[chunk, 0, 1, None] * ox + J[chunk, 1, 1, None] * oy
            S = np.exp(-0.5 * sigma * sigma * (jt0 * jt0 + jt1 * jt1))
            phi = u[chunk, None] * ox + v[chunk, None] * oy
            val = (S * np.cos(phi)) @ coef.real - (S * np.sin(phi)) @ coef.imag
            out[chunk] += (wgt[chunk, None] * val).astype(dtype)


@numba.njit(cache=True, parallel=True)
def _terms_kernel(omega, re, im, count, rows, n_use, sector, L0, L1, S0, S1, frac, u, v, J, half_s2, K, ok,
                  out):
    """out[n] += sum over the two levels' bins of weight * S_k * (Re cos phi - Im sin phi)."""
    nch = out.shape[1]
    one = frac.dtype.type(1.0)
    for n in numba.prange(out.shape[0]):
        if not ok[n]:
            continue
        a = sector[n]
        for side in range(2):
            if side == 0:
                level, sub, wgt = L0[n], S0[n], one - frac[n]
            else:
                level, sub, wgt = L1[n], S1[n], frac[n]
                if wgt <= 0 or level == L0[n]:
                    continue
            if level < K or wgt <= 0:
                continue  # below the hybrid level the MIP has the full band
            r = rows[a, level, sub]
            if r < 0:
                continue
            m = min(count[r], n_use)
            j00, j01, j10, j11 = J[n, 0, 0], J[n, 0, 1], J[n, 1, 0], J[n, 1, 1]
            for i in range(m):
                ox = omega[r, i, 0]
                oy = omega[r, i, 1]
                p = j00 * ox + j10 * oy
                q = j01 * ox + j11 * oy
                sk = wgt * math.exp(-half_s2 * (p * p + q * q))
                phi = ox * u[n] + oy * v[n]
                cp = math.cos(phi) * sk
                sp = math.sin(phi) * sk
                for c in range(nch):
                    out[n, c] += re[r, i, c] * cp - im[r, i, c] * sp


FILTERS.register("fourier", sample_fourier)
