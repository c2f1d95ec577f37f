"""Bump shading with Super Bump Mapping, Toksvig, normal averaging and a shade-averaging reference.

The kernels here turn the distribution of normals under a pixel's footprint into a
reflected radiance. The render stages that call them, and the scene keys that choose
the method, live in :mod:`fourtex.preview.stages.bump` (order 30: objects with a
``normal_map``) and :mod:`fourtex.preview.stages.lighting` (order 40: ``shading``,
``environment``, ``[light]``).

The normal map shares the object's texture coordinates (``uv_scale`` repeats it, like
the texture). Tangent space: x along +s (dP/ds), y up the image (-dP/dt), z their cross
product; a surface seen from the other side shows the mirrored relief.

Methods (per pixel, footprint ``J`` in normal-map texels, ``LOD = clamp(log2 l1)``):

* ``sbm``: the learned groups of the two SBM levels around LOD, bilinear over 4 texels
  each and blended by ``frac(LOD)``: up to ``8 k`` lobes of weight ``w_tap * w_group``,
  direction ``d``, mean length ``r = 1 - Q`` and the group's covariance (its shape);
* ``average``: the same trilinear blend of the levels' *mean* normals, renormalised:
  one sharp lobe;
* ``toksvig``: that mean, one lobe with ``r = |mean|``;
* ``reference``: shade averaging (thesis figure 167 b): supersampled conventional normal
  mapping. The Gaussian pixel filter mapped through J over ``|X| <= 3 sigma``, sampled
  at points spaced ``bump_reference_spacing`` (default 0.5) level-0 texel (a texture-space
  lattice inside the ellipse when the footprint's Gaussian is at least a texel wide, ``sigma * l2 >= 1``, else a screen
  grid along the footprint axes with >= 8 samples per axis), each sample shaded sharply
  with the renormalised bilinear interpolation of the level-0 normals. At most
  ``bump_max_samples`` per pixel (wider footprints take every step-th lattice point
  each way), counted and warned about.

At magnification (LOD < 1) every method reads level 0 the same way -- the renormalised
bilinear normal (SBM too: its level 0 is the map itself), so the methods differ only
where the footprint spans several texels.

Shading a lobe (direction ``d``, per-axis variance ``v`` from ``r``):

* ``envmap``: mirror the view vector about ``d``; the normal lobe is a vMF of
  ``kappa_n = (3r - r^3)/(1 - r^2)`` (:func:`fourtex.bump.sbm.vmf_kappa`), ``v = 1 / kappa_n``;
  its reflection has about ``kappa_n / 4`` (angles double); the pixel's own ray spread
  adds the variance ``(sigma * pixel angle)^2``; the environment is read at that blur
  (:func:`fourtex.bump.envmap.sample_env`) and weighted by the lobe weight;
* ``phong``: Blinn-Phong with Toksvig's factor: ``((1 + f s)/(1 + s)) max(0, d.h)^(f s)``
  with ``f = r / (r + s (1 - r))`` (:func:`fourtex.bump.sbm.toksvig_factor`), i.e.
  ``v = (1 - r) / r`` added to the Phong lobe's ``1 / s``, times the light colour
  (specular only).
* **Anisotropic lobes** (beyond the thesis; SBM groups with a covariance): the
  covariance, scaled to trace ``2 v``, splits into a major-axis variance ``lam1`` and a
  minor ``lam2``. The lobe becomes ``N <= bump_taps`` isotropic lobes evenly along the
  major axis on the sphere of normals (a uniform arc of variance ``lam1 - b2``, the
  shape of a curved surface's group), each of variance ``b2 >= lam2`` and mirrored
  exactly; spacing at most TAP_SPACING times a tap's whole blur (``b2`` plus what
  shading adds: the environment's level-0 blur and the pixel spread, in normal angles,
  or the Phong lobe's ``1 / s``), and ``b2`` grows past ``lam2`` when ``N`` would exceed
  ``bump_taps``. ``bump_taps = 1`` is the isotropic model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from fourtex._kernels.frames import frame, to_world
from fourtex._kernels.threads import for_row_blocks
from fourtex.bump.envmap import EnvMap, env_lookup
from fourtex.bump.normalmap import NormalMap
from fourtex.core.constants import LUMA
from fourtex.sampling.footprint import footprint

__all__ = [
    "BUMP_METHODS",
    "SHADING_MODELS",
    "ShadingModel",
    "shade_bump",
    "radiance_to_channels",
    "BumpStats",
    "BumpSampleCapWarning",
    "DEFAULT_LIGHT",
]

BUMP_METHODS = ("sbm", "toksvig", "average", "reference")
SHADING_MODELS = ("envmap", "phong")
_METHOD_CODE = {"average": 0, "toksvig": 1, "sbm": 2}
#: Phong light when a scene gives none: direction (towards the light), colour, exponent.
DEFAULT_LIGHT = {"direction": (0.3, 1.0, 0.5), "color": (1.0,), "exponent": 64.0}
#: Reference cap per pixel: texels summed (wide footprints; beyond it every step-th texel
#: in each direction) or grid samples (narrow ones); and the grid's minimum per axis.
REFERENCE_MAX_SAMPLES = 1 << 18
REFERENCE_MIN_SAMPLES = 8
#: Reference sample spacing, level-0 texels (scene key ``bump_reference_spacing``, at most
#: 0.5 so that a lattice under a Gaussian of std >= TEXEL_SUM_MIN_STD is >= 2 samples per
#: std). Measured on the sample bump crops: 0.5 -> 0.25 changes the reference by 0.010 RMSE.
REFERENCE_SPACING = 0.5
MAX_REFERENCE_SPACING = 0.5
#: Window of the reference, in pixel-filter standard deviations (|X| <= 3 sigma).
WINDOW = 3.0
#: Footprints whose Gaussian has a minor-axis std (sigma * l2) of at least this many texels
#: are summed on a texture-space lattice of the reference spacing (cheaper than the
#: screen grid for big footprints: no samples outside the ellipse, no anisotropy waste).
TEXEL_SUM_MIN_STD = 1.0
#: Most taps per elongated lobe (scene key ``bump_taps``; 1: isotropic lobes, the thesis's
#: model); past it the taps' own blur widens instead (see _shade_lobe). Tap spacing is at
#: most TAP_SPACING times a tap's blur: Gaussians spaced 2 sigma apart sum to a flat line
#: within 2 exp(-2 pi^2 / 4) = 1.4 %.
DEFAULT_TAPS = 16
MAX_TAPS = 256
TAP_SPACING = 2.0
#: Pixels per kernel call (bounds temporaries).
CHUNK = 1 << 14


class BumpSampleCapWarning(UserWarning):
    """Some reference bump pixels hit ``bump_max_samples`` (sampled more coarsely)."""


# --------------------------------------------------------------------------- shading model


class _Shader(NamedTuple):
    """The shading model as the kernels read it.

    Flat on purpose: numba reference-counts every array of a NamedTuple handed to an
    inline step, so a NamedTuple of arrays inside another costs that on every access
    (docs/choices.md, "Kernel arguments: NamedTuples at the entry, plain arrays in the steps (issue 8)").

    Attributes
    ----------
    mode : int
        0: environment map (``env_*``); 1: Phong (``light_*``).
    env_data : ndarray (P, C) float64
        The environment's levels, level after level, row-major
        (:class:`~fourtex.bump.envmap.EnvMap`; a 1x1 placeholder under Phong).
    env_offsets, env_widths, env_heights : ndarray (n_levels,) int64
        First row of each level in ``env_data``, and its size.
    env_kappa0 : float
        vMF concentration of level 0.
    env_levels : int
        ``n_levels``.
    light_dir : ndarray (3,) float64
        Unit vector towards the light, world space.
    light_color : ndarray (C,) float64
        Linear radiance scale per channel.
    light_exponent : float
        Blinn-Phong exponent ``s >= 0``.
    """

    mode: int
    env_data: np.ndarray
    env_offsets: np.ndarray
    env_widths: np.ndarray
    env_heights: np.ndarray
    env_kappa0: float
    env_levels: int
    light_dir: np.ndarray
    light_color: np.ndarray
    light_exponent: float


class _Frames(NamedTuple):
    """Per-pixel shading frames.

    Attributes
    ----------
    tangent, bitangent, normal : ndarray (N, 3) float64
        The surface's tangent frame, world space (:func:`fourtex.preview.geometry.tangent_frames`).
    to_camera : ndarray (N, 3) float64
        Unit vector towards the camera.
    ray_var : ndarray (N,) float64
        The reflected ray's own angular variance, ``(sigma * pixel angle)^2``, radians^2.
    """

    tangent: np.ndarray
    bitangent: np.ndarray
    normal: np.ndarray
    to_camera: np.ndarray
    ray_var: np.ndarray


class _Pixel(NamedTuple):
    """One pixel's row of `_Frames`, as scalars. Built once per pixel: the steps that run
    per lobe and tap read these rather than the arrays (an inline step handed a NamedTuple
    of arrays reference-counts each of them, which made bump shading 1.4x slower).

    Attributes
    ----------
    tangent, bitangent, normal : (float, float, float)
        The surface's tangent frame, world space.
    to_camera : (float, float, float)
        Unit vector towards the camera.
    ray_var : float
        The reflected ray's own angular variance, radians^2.
    """

    tangent: tuple
    bitangent: tuple
    normal: tuple
    to_camera: tuple
    ray_var: float


class _Lobe(NamedTuple):
    """One normal lobe in tangent space.

    Attributes
    ----------
    dx, dy, dz : float
        Unit direction.
    r : float
        Mean length ``1 - Q`` (1: one sharp normal).
    c_tt, c_tb, c_bb : float
        Covariance of its normals in the basis of :func:`frame` (all 0: isotropic).
    w : float
        Weight.
    """

    dx: float
    dy: float
    dz: float
    r: float
    c_tt: float
    c_tb: float
    c_bb: float
    w: float


class _Footprints(NamedTuple):
    """Per-pixel footprints of the reference.

    Attributes
    ----------
    s, t : ndarray (N,) float64
        Normalised coordinates on the normal map (any real value; wrapped).
    J : ndarray (N, 2, 2) float64
        ``d(u, v)/d(X, Y)``, level-0 normal-map texels per pixel.
    l1, l2 : ndarray (N,) float64
        Its singular values (texels per pixel).
    v1, v2 : ndarray (N, 2) float64
        Its screen-space axes.
    """

    s: np.ndarray
    t: np.ndarray
    J: np.ndarray
    l1: np.ndarray
    l2: np.ndarray
    v1: np.ndarray
    v2: np.ndarray


class _RefSettings(NamedTuple):
    """How the reference samples.

    Attributes
    ----------
    sigma : float
        Pixel-filter standard deviation, pixels.
    max_samples : int
        Samples (texels) per pixel before the lattice or grid is thinned.
    spacing : float
        Sample spacing, level-0 texels.
    """

    sigma: float
    max_samples: int
    spacing: float


@dataclass
class ShadingModel:
    """The scene's shading: ``mode`` 0 = envmap (``env``), 1 = phong (``light_*``)."""

    mode: int
    env: EnvMap | None
    light_dir: np.ndarray
    light_color: np.ndarray
    exponent: float

    @property
    def channels(self) -> int:
        return self.env.channels if self.mode == 0 else self.light_color.shape[0]

    def shader(self) -> _Shader:
        """The model as the kernels read it (a 1x1 placeholder environment without one)."""
        if self.env is None:
            z = np.zeros(1, np.int64)
            env = (np.zeros((1, 1)), z, z + 1, z + 1, 1.0, 1)
        else:
            e = self.env
            env = (e.data, e.offsets, e.widths, e.heights, e.kappa0, e.n_levels)
        return _Shader(int(self.mode), *env, self.light_dir, self.light_color, float(self.exponent))


# --------------------------------------------------------------------------- shading a lobe


@njit(cache=True, inline="always")
def _vmf_kappa(r):
    if r <= 0.0:
        return 0.0
    if r > 1.0:
        r = 1.0
    om = max(1.0 - r, 1e-12)
    return (3.0 * r - r * r * r) / (om * (1.0 + r))


@njit(cache=True, inline="always")
def _pixel(fr, n):
    """Row ``n`` of the frames ``fr`` as a `_Pixel`."""
    T, B, N, V = fr.tangent, fr.bitangent, fr.normal, fr.to_camera
    return _Pixel((T[n, 0], T[n, 1], T[n, 2]), (B[n, 0], B[n, 1], B[n, 2]), (N[n, 0], N[n, 1], N[n, 2]),
                  (V[n, 0], V[n, 1], V[n, 2]), fr.ray_var[n])


@njit(cache=True, inline="always")
def _shade_iso(nx, ny, nz, var, w, px, sh, out, row):
    """Add ``w`` times the radiance of an isotropic normal lobe to ``out[row]``: world unit
    normal ``n`` with per-axis angular variance ``var`` (radians^2; 0: one sharp normal),
    seen from the pixel ``px``."""
    vx, vy, vz = px.to_camera
    if sh.mode == 0:
        nv = nx * vx + ny * vy + nz * vz
        rx = 2.0 * nv * nx - vx
        ry = 2.0 * nv * ny - vy
        rz = 2.0 * nv * nz - vz
        # Reflection doubles angles (4 var), and the pixel ray adds its own spread.
        tot = 4.0 * var + px.ray_var
        env_lookup(sh.env_data, sh.env_offsets, sh.env_widths, sh.env_heights, (sh.env_kappa0, sh.env_levels),
                   (rx, ry, rz), 1.0 / tot if tot > 0.0 else 1e300, out, row, w)
    else:
        hx = sh.light_dir[0] + vx
        hy = sh.light_dir[1] + vy
        hz = sh.light_dir[2] + vz
        hl = math.sqrt(hx * hx + hy * hy + hz * hz)
        if hl == 0.0:
            return
        c = (nx * hx + ny * hy + nz * hz) / hl
        # Toksvig: the lobe's variance adds to the Phong lobe's 1/s: f s = 1 / (1/s + var).
        lexp = sh.light_exponent
        f = 1.0 / (1.0 + lexp * var) if var < 1e30 else 0.0
        fs = f * lexp
        val = (1.0 + fs) / (1.0 + lexp) * (max(c, 0.0) ** fs)
        for ch in range(out.shape[1]):
            out[row, ch] += w * val * sh.light_color[ch]


@njit(cache=True, inline="always")
def _lobe_normal(lobe, px):
    """The lobe's direction in world space, unit: ``(nx, ny, nz, dx, dy, dz)`` with ``d`` the
    tangent-space direction used (the geometric normal and (0, 0, 1) if it vanishes)."""
    nx, ny, nz = to_world(lobe.dx, lobe.dy, lobe.dz, px.tangent, px.bitangent, px.normal)
    ln = math.sqrt(nx * nx + ny * ny + nz * nz)
    if ln == 0.0:
        return px.normal[0], px.normal[1], px.normal[2], 0.0, 0.0, 1.0
    return nx / ln, ny / ln, nz / ln, lobe.dx, lobe.dy, lobe.dz


@njit(cache=True, inline="always")
def _lobe_variance(r, mode):
    """Per-axis variance of a lobe of mean length ``r``: envmap ``1 / kappa_n`` of the vMF,
    phong Toksvig's ``(1 - r) / r``; 1e30 stands for a uniform lobe."""
    rr = min(max(r, 0.0), 1.0)
    if rr >= 1.0:
        return 0.0
    if mode == 0:
        kn = _vmf_kappa(rr)
        return 1.0 / kn if kn > 1e-30 else 1e30
    return (1.0 - rr) / rr if rr > 1e-30 else 1e30


@njit(cache=True, inline="always")
def _shading_blur(sh, ray_var):
    """The blur shading adds to every tap anyway, in normal angles (radians^2): the
    environment's level-0 blur and the pixel ray, halved back, or the Phong lobe's 1/s."""
    if sh.mode == 0:
        return 0.25 * (1.0 / sh.env_kappa0 + ray_var)
    return 1.0 / sh.light_exponent if sh.light_exponent > 0.0 else 0.0


@njit(cache=True, inline="always")
def _arc_taps(lam1, lam2, fl2, taps):
    """Taps along the major axis: ``(count, b2, half_span)``.

    A uniform arc (what a group of a curved surface is) of variance ``lam1 - b2``, as
    ``count`` equal taps spaced ``h``, each an isotropic lobe of variance ``b2 >= lam2``
    across. The taps blend smoothly when h <= TAP_SPACING times the blur a tap really has
    (``b2 + fl2``); past ``taps`` taps, ``b2`` grows instead. The arc spans
    ``[-half_span, half_span]`` radians.
    """
    rho2 = TAP_SPACING * TAP_SPACING
    b2 = lam2
    vp = lam1 - b2
    need = 1.0 + 12.0 * vp / (rho2 * (b2 + fl2)) if b2 + fl2 > 0.0 else 1e300
    if need > taps * taps:
        nt = taps
        b2 = max(lam2, (12.0 * lam1 - rho2 * fl2 * (nt * nt - 1)) / (12.0 + rho2 * (nt * nt - 1)))
        vp = lam1 - b2
    else:
        nt = max(2, int(math.ceil(math.sqrt(need) - 1e-9)))
    # Keep the arc within 90 degrees of d (a wider one would wrap the sphere): the rest
    # of the variance goes into the taps' blur.
    vp_max = (0.25 * math.pi * math.pi / 3.0) * (nt * nt - 1.0) / (nt * nt)
    if vp > vp_max:
        vp = vp_max
        b2 = lam1 - vp
    return nt, b2, nt * math.sqrt(3.0 * vp / (nt * nt - 1.0))


@njit(cache=True, inline="always")
def _major_axis(a00, a01, a11, lam1, d, nw, px):
    """The major axis of the shaped covariance ``[[a00, a01], [a01, a11]]`` (eigenvalue
    ``lam1``, in the frame of tangent direction ``d``) as a world unit vector exactly
    orthogonal to the world normal ``nw``, so the taps stay on the great circle of normals
    through it."""
    if abs(a01) > 1e-300:
        et, eb = lam1 - a11, a01
    elif a00 >= a11:
        et, eb = 1.0, 0.0
    else:
        et, eb = 0.0, 1.0
    le = math.sqrt(et * et + eb * eb)
    et /= le
    eb /= le
    ttx, tty, ttz, bbx, bby, bbz = frame(d[0], d[1], d[2])
    ux = et * ttx + eb * bbx
    uy = et * tty + eb * bby
    uz = et * ttz + eb * bbz
    ex, ey, ez = to_world(ux, uy, uz, px.tangent, px.bitangent, px.normal)
    en = ex * nw[0] + ey * nw[1] + ez * nw[2]
    ex -= en * nw[0]
    ey -= en * nw[1]
    ez -= en * nw[2]
    le = math.sqrt(ex * ex + ey * ey + ez * ez)
    return ex / le, ey / le, ez / le


@njit(cache=True, inline="always")
def _shade_lobe(lobe, px, sh, taps, out, row):
    """Add the radiance of one normal lobe (a `_Lobe`) of the pixel ``px`` to ``out[row]``.

    ``r`` sets the per-axis variance ``v`` of the shading model (envmap: ``1 / kappa_n``
    of the vMF; phong: Toksvig's ``(1 - r) / r``); the covariance only shapes it (trace
    ``2 v``). An elongated lobe is shaded as up to ``taps`` equal-weight isotropic lobes
    evenly along its major axis *on the sphere of normals* (a uniform arc), each mirrored
    exactly (the reflections of an arc of normals are not a great circle), with the
    residual variance as their blur.
    """
    nx, ny, nz, dx, dy, dz = _lobe_normal(lobe, px)
    viso = _lobe_variance(lobe.r, sh.mode)
    tr = lobe.c_tt + lobe.c_bb
    if viso == 0.0 or viso >= 1e30 or not tr > 0.0:
        _shade_iso(nx, ny, nz, viso, lobe.w, px, sh, out, row)
        return
    # Eigen-decomposition of the shaped covariance (trace 2 viso) in the (t, b) basis.
    f = 2.0 * viso / tr
    a00, a01, a11 = lobe.c_tt * f, lobe.c_tb * f, lobe.c_bb * f
    half = 0.5 * (a00 + a11)
    dd = math.sqrt(0.25 * (a00 - a11) * (a00 - a11) + a01 * a01)
    lam1 = half + dd
    lam2 = max(half - dd, 0.0)
    if taps < 2 or lam1 - lam2 <= 1e-6 * lam1:
        _shade_iso(nx, ny, nz, 0.5 * (lam1 + lam2), lobe.w, px, sh, out, row)
        return
    nt, b2, half_span = _arc_taps(lam1, lam2, _shading_blur(sh, px.ray_var), taps)
    ex, ey, ez = _major_axis(a00, a01, a11, lam1, (dx, dy, dz), (nx, ny, nz), px)
    wt = lobe.w / nt
    for i in range(nt):
        u = (2.0 * i + 1.0 - nt) / nt * half_span
        cu = math.cos(u)
        su = math.sin(u)
        _shade_iso(nx * cu + su * ex, ny * cu + su * ey, nz * cu + su * ez, b2, wt, px, sh, out, row)


# --------------------------------------------------------------------------- pyramid methods


@njit(cache=True, inline="always")
def _level_pair(lo, nlev):
    """The finer level of a LOD and the blend ``frac`` towards the next."""
    L0 = int(math.floor(lo))
    if L0 > nlev - 1:
        L0 = nlev - 1
    return L0, lo - L0


@njit(cache=True, inline="always")
def _texel_corner(sn, tn, W, H):
    """Bilinear set-up on a W x H level at wrapped (sn, tn): the lower texel corner
    ``(x0, y0)`` (floats) and the fractions ``(fx, fy)``."""
    x = (sn - math.floor(sn)) * W - 0.5
    y = (tn - math.floor(tn)) * H - 0.5
    x0 = math.floor(x)
    y0 = math.floor(y)
    return x0, y0, x - x0, y - y0


@njit(cache=True, inline="always")
def _shade_mean(code, taps, m, px, sh, out, n):
    """The blended mean normal ``m = (mx, my, mz, w_level0)`` as one lobe: sharp (average,
    SBM level 0 with weight w_level0) or of mean length ``|m|`` (Toksvig)."""
    mx, my, mz, w_level0 = m
    ml = math.sqrt(mx * mx + my * my + mz * mz)
    if ml > 0.0:
        dx, dy, dz = mx / ml, my / ml, mz / ml
    else:
        dx, dy, dz = 0.0, 0.0, 1.0
    r = 1.0 if code != 1 else min(ml, 1.0)
    lobe = _Lobe(dx, dy, dz, r, 0.0, 0.0, 0.0, 1.0 if code != 2 else w_level0)
    _shade_lobe(lobe, px, sh, taps, out, n)


@njit(cache=True, nogil=True)
def _shade_kernel(code, taps, pyr, s, t, lod, fr, sh, out):
    """Radiance of a pyramid method (``code``: ``_METHOD_CODE``; ``taps``: most taps per
    elongated lobe) on its packed pyramid ``pyr`` (:class:`~fourtex.bump.normalmap.PackedSBM`)
    for pixels at (s, t) with LOD ``lod`` (N,), frames ``fr`` and shader ``sh``, added to
    ``out`` (N, C). Per level, bilinear over 4 texels: SBM groups are shaded at once
    (levels >= 1), mean normals are blended into one lobe. The pyramid's arrays leave
    their NamedTuple here, once, and the texel loop stays in this loop (an inline step
    with array arguments and a loop costs reference counting per call).
    """
    dirs, weights, spreads, covs = pyr.dirs, pyr.weights, pyr.spreads, pyr.covs
    offs, widths, heights, ks = pyr.offsets, pyr.widths, pyr.heights, pyr.ks
    nlev = offs.shape[0]
    for n in range(s.shape[0]):
        px = _pixel(fr, n)
        L0, fl = _level_pair(lod[n], nlev)
        mx = my = mz = w_level0 = 0.0
        for side in range(2):
            L = L0 + side
            wl = 1.0 - fl if side == 0 else fl
            if wl <= 0.0 or L >= nlev:
                continue
            W, H, K = widths[L], heights[L], ks[L]
            x0, y0, fx, fy = _texel_corner(s[n], t[n], W, H)
            for tap in range(4):
                ix = (int(x0) + (tap & 1)) % W
                iy = (int(y0) + (tap >> 1)) % H
                wt = wl * (fx if tap & 1 else 1.0 - fx) * (fy if tap >> 1 else 1.0 - fy)
                if wt <= 0.0:
                    continue
                base = offs[L] + (iy * W + ix) * K
                if code == 2 and L > 0:
                    for b in range(base, base + K):
                        if weights[b] > 0.0:
                            lobe = _Lobe(dirs[b, 0], dirs[b, 1], dirs[b, 2], 1.0 - spreads[b],
                                         covs[b, 0], covs[b, 1], covs[b, 2], wt * weights[b])
                            _shade_lobe(lobe, px, sh, taps, out, n)
                else:
                    # Mean normals; for SBM only level 0 (the map itself, bilinear normals).
                    mx += wt * dirs[base, 0]
                    my += wt * dirs[base, 1]
                    mz += wt * dirs[base, 2]
                    if code == 2:
                        w_level0 += wt
        if code != 2 or w_level0 > 0.0:
            _shade_mean(code, taps, (mx, my, mz, w_level0), px, sh, out, n)


# --------------------------------------------------------------------------- reference


@njit(cache=True, inline="always")
def _bilinear_normal(normals, u, v):
    """Renormalised bilinear interpolation of the level-0 normals at texel coords (u, v)."""
    H = normals.shape[0]
    W = normals.shape[1]
    x0 = math.floor(u)
    y0 = math.floor(v)
    fx = u - x0
    fy = v - y0
    ix0 = int(x0) % W
    iy0 = int(y0) % H
    ix1 = (ix0 + 1) % W
    iy1 = (iy0 + 1) % H
    w00 = (1 - fx) * (1 - fy)
    w10 = fx * (1 - fy)
    w01 = (1 - fx) * fy
    w11 = fx * fy
    nx = (w00 * normals[iy0, ix0, 0] + w10 * normals[iy0, ix1, 0]
          + w01 * normals[iy1, ix0, 0] + w11 * normals[iy1, ix1, 0])
    ny = (w00 * normals[iy0, ix0, 1] + w10 * normals[iy0, ix1, 1]
          + w01 * normals[iy1, ix0, 1] + w11 * normals[iy1, ix1, 1])
    nz = (w00 * normals[iy0, ix0, 2] + w10 * normals[iy0, ix1, 2]
          + w01 * normals[iy1, ix0, 2] + w11 * normals[iy1, ix1, 2])
    ln = math.sqrt(nx * nx + ny * ny + nz * nz)
    if ln == 0.0:
        return 0.0, 0.0, 1.0
    return nx / ln, ny / ln, nz / ln


@njit(cache=True, inline="always")
def _shade_sample(normals, u, v, g, px, sh, acc):
    """One reference sample: the bilinear normal at texel coords (u, v), shaded sharply with weight g."""
    nx, ny, nz = _bilinear_normal(normals, u, v)
    _shade_lobe(_Lobe(nx, ny, nz, 1.0, 0.0, 0.0, 0.0, g), px, sh, 1, acc, 0)


@njit(cache=True, inline="always")
def _lattice_form(J, n, R, h):
    """Quadratic form ``M = J^-T J^-1`` of a texture-space offset (``m00, m01, m11``), the
    window's half-height ``hv`` (texels) and its lattice point count ``area``."""
    a, b, c_, d = J[n, 0, 0], J[n, 0, 1], J[n, 1, 0], J[n, 1, 1]
    det = a * d - b * c_
    ia, ib, ic, idd = d / det, -b / det, -c_ / det, a / det
    m00 = ia * ia + ic * ic
    m01 = ia * ib + ic * idd
    m11 = ib * ib + idd * idd
    return m00, m01, m11, R * math.sqrt(c_ * c_ + d * d), math.pi * R * R * abs(det) / (h * h)


@njit(cache=True, inline="always")
def _lattice_sum(fp, px, sh, normals, opt, n, u0, w0, acc):
    """Wide footprint: a texture-space lattice of spacing h inside |J^-1 (u - u0)| <= R,
    each point weighted by the Gaussian there (for a std >= 2h the lattice sum of the
    Gaussian alone is exact to ~exp(-8 pi^2)); every step-th point each way past the
    cap. Returns ``(weight sum, samples, capped 0/1)``."""
    R = WINDOW * opt.sigma
    h = opt.spacing
    m00, m01, m11, hv, area = _lattice_form(fp.J, n, R, h)
    step = 1
    capped = 0
    if area > opt.max_samples:
        capped = 1
        step = int(math.ceil(math.sqrt(area / opt.max_samples)))
    wsum = 0.0
    cnt = 0
    for qy in range(int(math.ceil((w0 - hv) / h)), int(math.floor((w0 + hv) / h)) + 1, step):
        dv = qy * h - w0
        disc = (m01 * m01 - m00 * m11) * dv * dv + m00 * R * R
        if disc < 0.0:
            continue
        sq = math.sqrt(disc)
        x_lo = int(math.ceil((u0 + (-m01 * dv - sq) / m00) / h))
        x_hi = int(math.floor((u0 + (-m01 * dv + sq) / m00) / h))
        for qx in range(x_lo, x_hi + 1, step):
            du = qx * h - u0
            q = m00 * du * du + 2.0 * m01 * du * dv + m11 * dv * dv
            g = math.exp(-q / (2.0 * opt.sigma * opt.sigma))
            _shade_sample(normals, qx * h, qy * h, g, px, sh, acc)
            wsum += g
            cnt += 1
    return wsum, cnt, capped


@njit(cache=True, inline="always")
def _grid_size(l1, l2, R, spacing, max_samples):
    """Screen-grid samples along the footprint axes, spaced <= spacing texels (at least
    REFERENCE_MIN_SAMPLES per axis), scaled down past the cap: ``(n1, n2, capped 0/1)``."""
    n1 = max(REFERENCE_MIN_SAMPLES, int(math.ceil(2.0 * R * l1 / spacing)) + 1)
    n2 = max(REFERENCE_MIN_SAMPLES, int(math.ceil(2.0 * R * l2 / spacing)) + 1)
    if n1 * n2 > max_samples:
        f = math.sqrt(max_samples / (n1 * n2))
        n1 = max(REFERENCE_MIN_SAMPLES, int(n1 * f))
        return n1, max(REFERENCE_MIN_SAMPLES, int(max_samples // n1)), 1
    return n1, n2, 0


@njit(cache=True, inline="always")
def _grid_sum(fp, px, sh, normals, opt, n, u0, w0, acc, wsum):
    """Narrow footprint: the Gaussian sampled on a screen grid along the footprint axes.
    Returns ``(wsum plus the weight sum, samples, capped 0/1)``."""
    R = WINDOW * opt.sigma
    J = fp.J
    n1, n2, capped = _grid_size(fp.l1[n], fp.l2[n], R, opt.spacing, opt.max_samples)
    for i in range(n1):
        a = -R + 2.0 * R * i / (n1 - 1)
        for k in range(n2):
            b = -R + 2.0 * R * k / (n2 - 1)
            g = math.exp(-(a * a + b * b) / (2.0 * opt.sigma * opt.sigma))
            X = a * fp.v1[n, 0] + b * fp.v2[n, 0]
            Y = a * fp.v1[n, 1] + b * fp.v2[n, 1]
            u = u0 + J[n, 0, 0] * X + J[n, 0, 1] * Y
            v = w0 + J[n, 1, 0] * X + J[n, 1, 1] * Y
            _shade_sample(normals, u, v, g, px, sh, acc)
            wsum += g
    return wsum, n1 * n2, capped


@njit(cache=True)
def _reference_kernel(fp, fr, sh, normals, opt, out, counts):
    """Shade averaging: per pixel the Gaussian-weighted mean radiance of sharply shaded
    bilinear normals (module docstring) into ``out`` (N, C); samples per pixel into
    ``counts``; returns the pixels that hit the cap."""
    H = normals.shape[0]
    W = normals.shape[1]
    C = out.shape[1]
    acc = np.empty((1, C))
    capped = 0
    for n in range(fp.s.shape[0]):
        px = _pixel(fr, n)
        u0 = (fp.s[n] - math.floor(fp.s[n])) * W - 0.5
        w0 = (fp.t[n] - math.floor(fp.t[n])) * H - 0.5
        for c in range(C):
            acc[0, c] = 0.0
        wsum = 0.0
        cnt = 0
        if opt.sigma * fp.l2[n] >= TEXEL_SUM_MIN_STD:
            wsum, cnt, cap = _lattice_sum(fp, px, sh, normals, opt, n, u0, w0, acc)
            capped += cap
        if cnt == 0:
            wsum, cnt, cap = _grid_sum(fp, px, sh, normals, opt, n, u0, w0, acc, wsum)
            capped += cap
        counts[n] = cnt
        for c in range(C):
            out[n, c] = acc[0, c] / wsum
    return capped


# --------------------------------------------------------------------------- driver


@dataclass
class BumpStats:
    """Counts of one bump shading call."""

    pixels: int = 0
    reference_samples: int = 0
    reference_capped: int = 0
    max_samples_per_pixel: int = 0


# long: one keyword per scene key of bump shading (the bump stage passes them by name).
def shade_bump(normal_map: NormalMap, method: str, shading: ShadingModel, s, t, J, frames, *,
               sigma: float = 0.5, pixel_angle: float = 0.0, vectors=None, bump_scale: float = 1.0,
               max_samples: int = REFERENCE_MAX_SAMPLES, taps: int = None,
               reference_spacing: float = REFERENCE_SPACING,
               stats: BumpStats | None = None) -> np.ndarray:
    """Reflected radiance of bump-mapped pixels.

    The keyword options are the scene's keys of bump shading, one each (the bump stage
    passes them by name), hence more than the usual ten parameters.

    Parameters
    ----------
    normal_map : NormalMap
    method : {"sbm", "toksvig", "average", "reference"}
    shading : ShadingModel
    s, t : ndarray (N,)
        Normalised coordinates on the normal map (any real value; wrapped).
    J : ndarray (N, 2, 2)
        ``d(u, v)/d(X, Y)`` in level-0 *normal-map* texels per pixel.
    frames : tuple of ndarray (N, 3)
        ``(T, B, N, V)``: tangent frame and unit vector towards the camera
        (:func:`tangent_frames`).
    sigma : float
        Gaussian pixel filter, pixels.
    pixel_angle : float
        Radians per pixel of the camera; ``sigma * pixel_angle`` is the reflected ray's
        own spread.
    vectors, bump_scale :
        SBM exemplars (``"auto"``, int, or None for the map's default) and bump scale.
    max_samples : int
        Reference sample cap per pixel.
    reference_spacing : float
        Reference sample spacing, level-0 texels, in (0, 0.5].
    taps : int, optional
        Most shading taps along an elongated SBM lobe (default DEFAULT_TAPS; 1: every
        lobe isotropic, as in the thesis). Lobes without a covariance (Toksvig, average,
        version-1 SBM files) are isotropic whatever this is.
    stats : BumpStats, optional
        Filled in.

    Returns
    -------
    ndarray (N, C)
        Radiance, C = the shading model's channels.
    """
    if taps is None:
        taps = DEFAULT_TAPS
    if method not in BUMP_METHODS:
        raise ValueError(f"method must be one of {BUMP_METHODS}, got {method!r}")
    if isinstance(taps, bool) or not isinstance(taps, (int, np.integer)) or not 1 <= taps <= MAX_TAPS:
        raise ValueError(f"taps must be an integer in 1..{MAX_TAPS}, got {taps!r}")
    if not 0.0 < reference_spacing <= MAX_REFERENCE_SPACING:
        raise ValueError(f"reference_spacing must be in (0, {MAX_REFERENCE_SPACING}], got {reference_spacing!r}")
    s = np.ascontiguousarray(s, dtype=np.float64)
    t = np.ascontiguousarray(t, dtype=np.float64)
    J = np.ascontiguousarray(J, dtype=np.float64)
    n = s.shape[0]
    T, B, N, V = (np.ascontiguousarray(a, dtype=np.float64) for a in frames)
    fr = _Frames(T, B, N, V, np.full(n, (sigma * pixel_angle) ** 2))
    sh = shading.shader()
    out = np.zeros((n, shading.channels))
    st = stats if stats is not None else BumpStats()
    st.pixels += n
    if n == 0:
        return out
    if method == "reference":
        opt = _RefSettings(float(sigma), int(max_samples), float(reference_spacing))
        _shade_reference(normal_map.normals(bump_scale), s, t, J, fr, sh, opt, out, st)
        return out
    pk = normal_map.sbm(vectors, bump_scale) if method == "sbm" else normal_map.means(bump_scale)
    fp = footprint(J, n_levels=int(pk.offsets.shape[0]))
    code = _METHOD_CODE[method]

    def run(a, b):   # rows a..b on a worker thread (pixels are independent: the same bits)
        _shade_kernel(code, int(taps), pk, s[a:b], t[a:b], fp.lod[a:b], _Frames(*(x[a:b] for x in fr)), sh, out[a:b])

    for_row_blocks(run, n)
    return out


def _shade_reference(normals, s, t, J, fr, sh, opt, out, st):
    """The reference in chunks of CHUNK pixels (bounds the footprint temporaries); counts into ``st``."""
    for lo in range(0, s.shape[0], CHUNK):
        sl = slice(lo, lo + CHUNK)
        fp = footprint(J[sl], n_levels=1)
        counts = np.zeros(fp.l1.shape[0], np.int64)
        # The raw minor axis (J v2 = l2 e2) is what the grid must resolve.
        fps = _Footprints(s[sl], t[sl], J[sl], fp.l1, fp.l2, fp.v1, fp.v2)
        frs = _Frames(*(a[sl] for a in fr))
        capped = _reference_kernel(fps, frs, sh, normals, opt, out[sl], counts)
        st.reference_capped += int(capped)
        st.reference_samples += int(counts.sum())
        st.max_samples_per_pixel = max(st.max_samples_per_pixel, int(counts.max()))


def radiance_to_channels(rad: np.ndarray, c: int) -> np.ndarray:
    if rad.shape[1] == c:
        return rad
    if rad.shape[1] == 1:
        return np.repeat(rad, c, axis=1)
    if c == 1:
        return (rad[:, :3] @ LUMA)[:, None]
    return rad[:, :c]
