"""Latitude-longitude environment maps with pre-blurred levels (the reflection side of SBM shading).

Directions are world vectors ``(x, y, z)`` with +y up. A lat-long map ``E[row, col, c]``
of size ``H x W`` covers the sphere: column ``i`` is centred on the longitude
``phi = ((i + 0.5) / W - 0.5) * 2 pi`` with ``phi = atan2(x, -z)`` (so the map's centre
column looks along -z, the default camera direction), row ``j`` on the polar angle
``theta = (j + 0.5) / H * pi`` measured from +y (row 0 is the zenith). The solid angle
of a texel of row ``j`` is ``(2 pi / W) (cos theta_top - cos theta_bottom)``; they sum
to ``4 pi``.

Blurred levels
--------------
Level 0 is the map itself; it stands for a von Mises-Fisher (vMF) blur whose per-axis
angular standard deviation is half a texel, ``sigma_0 = pi / (2 H)``, i.e.
``kappa_0 = 1 / sigma_0^2``. Level ``j >= 1`` is the map convolved on the sphere with the
normalised vMF kernel ``exp(kappa_j (cos d - 1))`` of ``kappa_j = kappa_0 / 4^j``
(``sigma_j = 2^j sigma_0``), stored at ``W >> (j - 1)`` by ``H >> (j - 1)`` (at least
8 x 4, and at most two texels per ``sigma_j`` along each axis), so its blur stays about
one of its own texels wide and a map of any shape blurs in time linear in its size. Levels stop at the first
``kappa_j < 0.1`` (nearly uniform); one last 8 x 4 level holds the map's mean (kappa 0).

The convolution *scatters*: every level-0 texel spreads its energy (radiance times solid
angle) over the output texels with kernel weights normalised over the outputs, so each
blurred level keeps the solid-angle-weighted mean of the map exactly (to rounding), at
any resolution. The kernel is cut where it falls below ``exp(-CUT)`` of its peak.

Lookup
------
:func:`sample_env` takes a direction and a concentration ``kappa`` (the lobe's blur):
the continuous level ``x = log4(kappa_0 / kappa)`` clamped to the level range, bilinear
within each of the two levels around ``x`` (longitude wraps, latitude clamps at the
poles), blended linearly in ``x``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np
from numba import njit

from fourtex.core.errors import FourtexError
from fourtex.io.images import read_image

__all__ = ["EnvMap", "build_envmap", "load_envmap", "sample_env", "direction_to_latlong",
           "latlong_directions", "texel_solid_angles", "CUT", "KAPPA_STOP"]

#: Kernel cut: weights below exp(-CUT) of the peak are dropped (exp(-20) = 2e-9).
CUT = 20.0
#: Blurred levels stop at the first kappa below this (the vMF density then varies by
#: less than exp(2 * 0.1) = 1.22 over the whole sphere); a mean level follows.
KAPPA_STOP = 0.1
#: Smallest blurred-level size.
MIN_W, MIN_H = 8, 4
#: Most texels a blurred level spends per blur width sigma_j along an axis (a 2:1 map's
#: levels use 1); beyond it a level holds no detail its blur keeps.
BLUR_TEXELS = 2.0


@dataclass(frozen=True)
class EnvMap:
    """An environment map and its blurred levels, packed for the numba kernels.

    Attributes
    ----------
    data : ndarray (sum of H_j W_j, C) float64
        All levels' texels, level after level, each row-major.
    offsets : ndarray (n_levels,) int64
        First row of each level in ``data``.
    widths, heights : ndarray (n_levels,) int64
    kappas : ndarray (n_levels,) float64
        Each level's vMF concentration (level 0: ``kappa_0``; the last: 0).
    channels : int
    name : str
    """

    data: np.ndarray
    offsets: np.ndarray
    widths: np.ndarray
    heights: np.ndarray
    kappas: np.ndarray
    channels: int
    name: str = ""

    @property
    def n_levels(self) -> int:
        return int(self.offsets.shape[0])

    @property
    def kappa0(self) -> float:
        return float(self.kappas[0])

    def level(self, j: int) -> np.ndarray:
        """Level ``j`` as an (H_j, W_j, C) view."""
        if not 0 <= j < self.n_levels:
            raise ValueError(f"level must be in 0..{self.n_levels - 1}, got {j}")
        o, w, h = int(self.offsets[j]), int(self.widths[j]), int(self.heights[j])
        return self.data[o:o + w * h].reshape(h, w, self.channels)


# --------------------------------------------------------------------------- geometry


def latlong_directions(width: int, height: int) -> np.ndarray:
    """Unit directions of the texel centres of a ``width x height`` lat-long map, (H, W, 3)."""
    phi = ((np.arange(width) + 0.5) / width - 0.5) * 2.0 * math.pi
    theta = (np.arange(height) + 0.5) / height * math.pi
    st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
    x = st * np.sin(phi)[None, :]
    z = -st * np.cos(phi)[None, :]
    y = np.broadcast_to(ct, x.shape)
    return np.stack([x, y, z], axis=-1)


def texel_solid_angles(width: int, height: int) -> np.ndarray:
    """Solid angle of each row's texels, (H,) steradians; ``W * sum`` is exactly ``4 pi`` to rounding."""
    edges = np.cos(np.arange(height + 1) / height * math.pi)
    return (2.0 * math.pi / width) * (edges[:-1] - edges[1:])


def direction_to_latlong(d, width: int, height: int):
    """Continuous texel coordinates ``(x, y)`` (texel centres at integers) of directions (N, 3)."""
    d = np.asarray(d, dtype=np.float64)
    n = np.linalg.norm(d, axis=-1)
    phi = np.arctan2(d[..., 0], -d[..., 2])
    theta = np.arccos(np.clip(d[..., 1] / n, -1.0, 1.0))
    return (phi / (2 * math.pi) + 0.5) * width - 0.5, theta / math.pi * height - 0.5


# --------------------------------------------------------------------------- blurring


@njit(cache=True)
def _scatter_level(src, sw, sh, dst, dw, dh, kappa, cut):
    """vMF blur of ``src`` (sh*sw, C) into ``dst`` (dh*dw, C) conserving radiance x solid angle."""
    C = src.shape[1]
    two_pi = 2.0 * math.pi
    # Output rows: polar angle, its cos/sin, solid angle per texel.
    ct_d = np.empty(dh)
    st_d = np.empty(dh)
    a_d = np.empty(dh)
    for r in range(dh):
        th = (r + 0.5) / dh * math.pi
        ct_d[r] = math.cos(th)
        st_d[r] = math.sin(th)
        a_d[r] = (two_pi / dw) * (math.cos(r / dh * math.pi) - math.cos((r + 1) / dh * math.pi))
    # 1 - cos d <= cut / kappa keeps every weight above exp(-cut).
    cos_cut = 1.0 - cut / kappa if kappa > 0 else -2.0
    dphi = two_pi / dw
    for j in range(sh):
        th_j = (j + 0.5) / sh * math.pi
        ct_j, st_j = math.cos(th_j), math.sin(th_j)
        a_j = (two_pi / sw) * (math.cos(j / sh * math.pi) - math.cos((j + 1) / sh * math.pi))
        for i in range(sw):
            phi_j = ((i + 0.5) / sw - 0.5) * two_pi
            # Pass 1: the normaliser over the outputs; pass 2: scatter.
            total = 0.0
            for p in range(2):
                for r in range(dh):
                    base = ct_j * ct_d[r]
                    cross = st_j * st_d[r]
                    if base + cross < cos_cut:
                        continue  # even the nearest longitude is beyond the cut
                    # Columns within the cut: cos dlon >= (cos_cut - base) / cross.
                    if cross <= 0.0:
                        lo_c, n_c = 0, dw
                    else:
                        q = (cos_cut - base) / cross
                        if q <= -1.0:
                            lo_c, n_c = 0, dw
                        else:
                            half = math.acos(min(q, 1.0))
                            c0 = int(math.floor((phi_j - half) / dphi + dw * 0.5 - 0.5))
                            c1 = int(math.ceil((phi_j + half) / dphi + dw * 0.5 - 0.5))
                            n_c = c1 - c0 + 1
                            lo_c = c0
                            if n_c >= dw:
                                lo_c, n_c = 0, dw
                    for cc in range(n_c):
                        c = (lo_c + cc) % dw
                        phi_c = ((c + 0.5) / dw - 0.5) * two_pi
                        cosd = base + cross * math.cos(phi_c - phi_j)
                        if cosd < cos_cut:
                            continue
                        w = math.exp(kappa * (cosd - 1.0)) * a_d[r]
                        if p == 0:
                            total += w
                        else:
                            f = w / total * a_j / a_d[r]
                            o = r * dw + c
                            s = j * sw + i
                            for ch in range(C):
                                dst[o, ch] += f * src[s, ch]


def _blur(image: np.ndarray, kappa: float, size) -> np.ndarray:
    h, w, c = image.shape
    dw, dh = size
    out = np.zeros((dh * dw, c))
    _scatter_level(np.ascontiguousarray(image.reshape(h * w, c)), w, h, out, dw, dh, float(kappa), CUT)
    return out.reshape(dh, dw, c)


def _halve(img: np.ndarray) -> np.ndarray:
    """2x2 solid-angle-weighted box reduction (keeps sum of radiance x solid angle exactly)."""
    h, w, c = img.shape
    a = texel_solid_angles(w, h)
    e = img * a[:, None, None]
    e = e[0::2] + e[1::2]
    e = e[:, 0::2] + e[:, 1::2]
    # Output texel solid angle = the sum of its four sources'.
    a2 = texel_solid_angles(w // 2, h // 2)
    return e / a2[:, None, None]


def _level_size(w: int, h: int, j: int, kappa: float) -> tuple[int, int]:
    """Size of blurred level ``j``: ``W >> (j - 1)`` by ``H >> (j - 1)`` (at least 8 x 4, at most the map),
    capped at BLUR_TEXELS texels per blur width ``sigma_j = 1 / sqrt(kappa)`` along each axis.

    The cap never bites for a 2:1 map (its levels are already one texel per sigma); it
    keeps a map whose texels are far finer along one axis than its blur (1 x 100000)
    from producing a level as large as itself, which made the scatter -- every source
    texel onto every output within the cut -- quadratic in the map size.
    """
    sigma = 1.0 / math.sqrt(kappa)
    cap_w = max(MIN_W, math.ceil(BLUR_TEXELS * 2.0 * math.pi / sigma))
    cap_h = max(MIN_H, math.ceil(BLUR_TEXELS * math.pi / sigma))
    dw = min(w, max(MIN_W, w >> (j - 1)), cap_w)
    dh = min(h, max(MIN_H, h >> (j - 1)), cap_h)
    return dw, dh


def build_envmap(image, *, name: str = "") -> EnvMap:
    """Blurred levels of a lat-long map (see the module docstring).

    Parameters
    ----------
    image : array_like (H, W, C) or (H, W)
        Linear radiance, finite and >= 0, any size (2:1 is usual), C in 1..4.

    Returns
    -------
    EnvMap
    """
    img = np.asarray(image, dtype=np.float64)
    if img.ndim == 2:
        img = img[:, :, None]
    if img.ndim != 3 or img.shape[0] < 1 or img.shape[1] < 1 or not 1 <= img.shape[2] <= 4:
        raise ValueError(f"environment must have shape (H, W) or (H, W, C) with C in 1..4, got {img.shape}")
    if not np.all(np.isfinite(img)):
        raise ValueError("environment has NaN or infinite values")
    if np.any(img < 0):
        raise ValueError("environment has negative radiance")
    h, w, c = img.shape
    kappa0 = 1.0 / (math.pi / (2.0 * h)) ** 2
    levels, kappas = [img], [kappa0]
    src = img
    j = 1
    while True:
        kappa = kappa0 / 4.0 ** j
        if kappa < KAPPA_STOP:
            break
        sh = _level_size(w, h, j, kappa)
        # Scatter from the finest reduction of the map still at least twice the output
        # size: its texels are at most half an output texel, well inside the blur.
        while src.shape[1] >= 4 * sh[0] and src.shape[0] >= 4 * sh[1] and src.shape[0] % 2 == 0 \
                and src.shape[1] % 2 == 0:
            src = _halve(src)
        levels.append(_blur(src, kappa, sh))
        kappas.append(kappa)
        j += 1
    # The mean (solid-angle weighted) as a constant last level.
    a = texel_solid_angles(w, h)
    mean = np.einsum("h,hwc->c", a, img) / (a.sum() * w)
    levels.append(np.broadcast_to(mean, (min(h, MIN_H), min(w, MIN_W), c)).copy())
    kappas.append(0.0)
    sizes = [(lv.shape[1], lv.shape[0]) for lv in levels]
    offsets = np.cumsum([0] + [sw * sh for sw, sh in sizes[:-1]]).astype(np.int64)
    data = np.concatenate([lv.reshape(-1, c) for lv in levels], axis=0)
    return EnvMap(data, offsets, np.array([s[0] for s in sizes], np.int64),
                  np.array([s[1] for s in sizes], np.int64), np.array(kappas), c, name)


_CACHE: dict = {}


def load_envmap(path) -> EnvMap:
    """Read a lat-long image (EXR/HDR linear; 8/16-bit as sRGB) and build its levels (cached per file).

    Raises
    ------
    FourtexError
        Unreadable file, or NaN/Inf/negative radiance.
    """


    st = os.stat(path)
    key = (str(path), st.st_mtime_ns, st.st_size)
    if key in _CACHE:
        return _CACHE[key]
    img = read_image(path)
    px = img.pixels
    if px.shape[2] in (2, 4):  # alpha is not radiance
        px = px[:, :, :-1]
    try:
        env = build_envmap(px, name=str(path))
    except ValueError as e:
        raise FourtexError(str(e), str(path)) from None
    if len(_CACHE) > 8:
        _CACHE.clear()
    _CACHE[key] = env
    return env


# --------------------------------------------------------------------------- lookup


@njit(cache=True, inline="always")
def _bilerp_level(data, off, w, h, dx, dy, dz, out, row, scale):
    n = math.sqrt(dx * dx + dy * dy + dz * dz)
    phi = math.atan2(dx, -dz)
    cy = min(max(dy / n, -1.0), 1.0) if n > 0 else 1.0
    theta = math.acos(cy)
    x = (phi / (2.0 * math.pi) + 0.5) * w - 0.5
    y = theta / math.pi * h - 0.5
    x0 = math.floor(x)
    y0 = math.floor(y)
    fx = x - x0
    fy = y - y0
    ix0 = int(x0) % w
    ix1 = (ix0 + 1) % w
    iy0 = min(max(int(y0), 0), h - 1)
    iy1 = min(max(int(y0) + 1, 0), h - 1)
    C = data.shape[1]
    w00 = (1 - fx) * (1 - fy) * scale
    w10 = fx * (1 - fy) * scale
    w01 = (1 - fx) * fy * scale
    w11 = fx * fy * scale
    for c in range(C):
        out[row, c] += (w00 * data[off + iy0 * w + ix0, c] + w10 * data[off + iy0 * w + ix1, c]
                   + w01 * data[off + iy1 * w + ix0, c] + w11 * data[off + iy1 * w + ix1, c])


@njit(cache=True, inline="always")
def env_lookup(data, offs, ws, hs, levels, d, kappa, out, row, scale):
    """Add ``scale * E(d, kappa)`` to ``out[row]`` (out (M, C)) — the numba building block of the shaders.

    ``data, offs, ws, hs``: the `EnvMap`'s arrays, loose (an inline step handed them in a
    tuple reference-counts each on every call, docs/choices.md "Kernel arguments");
    ``levels = (kappa_0, n_levels)``; ``d = (dx, dy, dz)`` the direction.
    """
    kappa0, nlev = levels
    dx, dy, dz = d
    if kappa >= kappa0:
        x = 0.0
    elif kappa <= 0.0:
        x = nlev - 1.0
    else:
        x = 0.5 * math.log2(kappa0 / kappa)
    x = min(max(x, 0.0), nlev - 1.0)
    j = int(math.floor(x))
    f = x - j
    if j >= nlev - 1:
        j = nlev - 1
        f = 0.0
    _bilerp_level(data, offs[j], ws[j], hs[j], dx, dy, dz, out, row, scale * (1.0 - f))
    if f > 0.0:
        _bilerp_level(data, offs[j + 1], ws[j + 1], hs[j + 1], dx, dy, dz, out, row, scale * f)


@njit(cache=True)
def _sample_many(data, offs, ws, hs, kappa0, nlev, d, kappa, out):
    for n in range(d.shape[0]):
        env_lookup(data, offs, ws, hs, (kappa0, nlev), (d[n, 0], d[n, 1], d[n, 2]), kappa[n], out, n, 1.0)


def sample_env(env: EnvMap, directions, kappa=np.inf) -> np.ndarray:
    """Radiance seen along ``directions`` (N, 3) blurred to concentration ``kappa`` (scalar or (N,)).

    ``kappa = inf`` (or >= ``kappa_0``) reads level 0; 0 gives the map's mean. Returns (N, C).
    """
    d = np.ascontiguousarray(np.asarray(directions, dtype=np.float64).reshape(-1, 3))
    k = np.ascontiguousarray(np.broadcast_to(np.asarray(kappa, dtype=np.float64), (d.shape[0],)))
    if np.any(np.isnan(k)) or np.any(k < 0):
        raise ValueError("kappa must be >= 0")
    out = np.zeros((d.shape[0], env.channels))
    _sample_many(env.data, env.offsets, env.widths, env.heights, env.kappa0, env.n_levels, d,
                 np.minimum(k, 1e300), out)
    return out
