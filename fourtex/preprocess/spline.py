"""The spline scheme's base: Gaussian-prefiltered cubic B-spline levels and their exact responses (docs/spline.md §1).

Level ``L`` (sizes of docs/design.md §4, spacing ``h = W / W_L`` level-0 texels along x,
``H / H_L`` along y) is the periodic cubic B-spline

    B_L(u, v) = sum_ij c_L[j, i] beta3(x - i) beta3(y - j),   x = (u + 0.5) / h - 0.5,

whose coefficients are the least-squares projection of the texture under an isotropic
Gaussian prefilter of standard deviation ``gamma_L h / 2`` level-0 texels, restricted to
the level's band (every frequency strictly below its Nyquist limit). Per axis, for a
frequency ``k`` with ``omega = 2 pi k / W`` and ``xi = 2 pi k / W_L`` (radians per level
texel),

    c^ = F_k * G(k) * b(xi) / A(xi),   G = exp(-v omega^2 / 2),  v = (gamma_L h / 2)^2,

with ``b(xi) = sinc(xi / 2)^4`` the cubic B-spline's transform and
``A(xi) = sum_m b(xi + 2 pi m)^2 = (2416 + 2382 cos xi + 240 cos 2xi + 2 cos 3xi) / 5040``
(the sampled degree-7 B-spline). The spline then holds frequency ``k`` itself with the
exact **response**

    R_L(k) = G_x(kx) G_y(ky) T(xi_x) T(xi_y),   T = b^2 / A   (0 outside the band),

plus images at ``xi + 2 pi m`` (per axis energy ``T - T^2``) that no term corrects. The
Fourier terms of the sets (:mod:`fourtex.preprocess.spline_sets`) are weighted with
``S_k - R`` (docs/spline.md §4), so with every frequency stored the sum is the
band-limited truth up to those images.

A bundle stores each level's spline *values at its knots* (``mip.exr``: a plain,
alias-free MIP any reader opens); the coefficients are recovered exactly by dividing the
level's DFT by ``V(xi) = (4 + 2 cos xi) / 6 >= 1/3`` (:func:`spline_coefficients`).

Footprints choose the base as an anisotropic probe set (:func:`probe_config`): the level
from the widened minor axis through the LOD map, a few probes along the major axis with
Gaussian weights for the rest of its variance. The same function runs in the filter and
in the set scoring, so the sets are ranked for exactly the base the filter evaluates.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import scipy.fft

from fourtex.core.constants import SPLINE_ELONGATIONS
from fourtex.core.levels import level_sizes
from fourtex.preprocess.fft2 import irfft2_hwc
from fourtex.preprocess.pyramid import band_limit
from fourtex.preprocess.spectrum import _workers, signed_freq

__all__ = ["bspline_hat", "bspline_gram", "axis_response", "level_gammas", "level_variances",
           "spline_pyramid", "spline_coefficients", "spline_values", "band_image", "response_tables", "lod_map",
           "inverse_lod_map", "probe_config", "probe_response", "elongation_class", "ELONGATIONS",
           "PROBE_SPACING", "PROBE_HALF_WIDTH"]

#: Elongation classes of the spline sets' bins: ``clamp(floor(log2(l1 / l2)), 0, ELONGATIONS - 1)``
#: (:data:`fourtex.core.constants.SPLINE_ELONGATIONS`).
ELONGATIONS = SPLINE_ELONGATIONS
#: Probe spacing at most this many standard deviations of the base's own blur along the
#: major axis: the probe comb's first alias then sits where the base passes
#: exp(-(2 pi / 2)^2 / 2) = 0.7% (measured: 2.5 costs 13% more error on the slope at 256²).
PROBE_SPACING = 2.0
#: Probes cover +-1.5 standard deviations of the variance they add (2.0 measured 4% worse
#: at the same probe count: the wider comb's spacing aliases sooner).
PROBE_HALF_WIDTH = 1.5


def bspline_hat(xi):
    """``b(xi) = (sin(xi/2) / (xi/2))^4``: the centred cubic B-spline's Fourier transform (xi in radians per knot)."""
    return np.sinc(np.asarray(xi, dtype=np.float64) / (2.0 * np.pi)) ** 4


def bspline_gram(xi):
    """``A(xi) = sum_m b(xi + 2 pi m)^2``: the DTFT of the degree-7 B-spline at the integers."""
    xi = np.asarray(xi, dtype=np.float64)
    return (2416.0 + 2382.0 * np.cos(xi) + 240.0 * np.cos(2.0 * xi) + 2.0 * np.cos(3.0 * xi)) / 5040.0


def _knot_transfer(xi):
    """``V(xi) = sum_n beta3(n) e^{-i xi n} = (4 + 2 cos xi) / 6``: spline values at knots from coefficients."""
    return (4.0 + 2.0 * np.cos(np.asarray(xi, dtype=np.float64))) / 6.0


def axis_response(n: int, n_level: int, gamma: float):
    """Coefficient multiplier and response along one axis of a level, per DFT index.

    Parameters
    ----------
    n : int
        Level-0 size along the axis.
    n_level : int
        The level's size along it.
    gamma : float
        Prefilter width: standard deviation ``gamma h / 2`` level-0 texels, ``h = n / n_level``.

    Returns
    -------
    multiplier, response : ndarray (n,) float64
        Indexed by ``k mod n`` for the signed frequency ``k``: ``G b / A`` and
        ``G b^2 / A`` inside the band ``|k| <= band_limit(n_level, 1)``, 0 outside.
    """
    k = signed_freq(n).astype(np.float64)
    lim = band_limit(n_level, 1.0)
    h = n / n_level
    xi = 2.0 * np.pi * k / n_level
    omega = 2.0 * np.pi * k / n
    g = np.exp(-0.5 * (0.5 * gamma * h) ** 2 * omega * omega)
    b = bspline_hat(xi)
    a = bspline_gram(xi)
    inside = np.abs(k) <= lim
    mult = np.where(inside, g * b / a, 0.0)
    resp = np.where(inside, g * b * b / a, 0.0)
    order = np.mod(signed_freq(n), n)
    out_m, out_r = np.empty(n), np.empty(n)
    out_m[order] = mult
    out_r[order] = resp
    return out_m, out_r


def level_gammas(n_levels: int, gamma0: float, gamma: float) -> np.ndarray:
    """``gamma_L`` per level: ``gamma0`` for level 0, ``gamma`` for the others."""
    g = np.full(n_levels, float(gamma))
    g[0] = float(gamma0)
    return g


def level_variances(width: int, height: int, gammas) -> np.ndarray:
    """Prefilter variances ``(n_levels, 2)`` in level-0 texels squared: ``(gamma_L h / 2)^2`` along x and y."""
    sizes = level_sizes(width, height)
    out = np.empty((len(sizes), 2))
    for L, (wl, hl) in enumerate(sizes):
        out[L, 0] = (0.5 * gammas[L] * width / wl) ** 2
        out[L, 1] = (0.5 * gammas[L] * height / hl) ** 2
    return out


def response_tables(width: int, height: int, gammas):
    """``(RX, RY)``: responses ``(n_levels, W)`` and ``(n_levels, H)``, indexed ``[L, k mod W]``.

    ``R_L(k) = RX[L, kx mod W] * RY[L, ky mod H]``. A split Nyquist frequency
    (``kx = +W/2``) reads the same entry as ``-W/2``: both are outside every band.
    """
    sizes = level_sizes(width, height)
    rx = np.empty((len(sizes), width))
    ry = np.empty((len(sizes), height))
    for L, (wl, hl) in enumerate(sizes):
        rx[L] = axis_response(width, wl, gammas[L])[1]
        ry[L] = axis_response(height, hl, gammas[L])[1]
    return rx, ry


def _band_factors(n: int, n_level: int, gamma: float, k: np.ndarray, values: bool) -> np.ndarray:
    """Per-axis factor of the band frequencies ``k`` (signed ints): ``G b / A`` (``values``: times ``V``)."""
    xi = 2.0 * np.pi * k / n_level
    omega = 2.0 * np.pi * k / n
    f = np.exp(-0.5 * (0.5 * gamma * n / n_level) ** 2 * omega * omega) * bspline_hat(xi) / bspline_gram(xi)
    return f * _knot_transfer(xi) if values else f


def _level_spectrum(spectrum, width, level_shape, gamma, values: bool):
    """Half spectrum of one level's coefficients (``values``: of its knot values), level-sized."""
    h = spectrum.shape[0]
    hl, wl = level_shape
    mx, my = band_limit(wl, 1.0), band_limit(hl, 1.0)
    ky = np.arange(-my, my + 1)
    kx = np.arange(0, mx + 1)
    # Level-L knots sit at level-0 coordinate u_i = i (W / W_L) + off_x (docs/design.md §4): a
    # phase ramp, separable like the factors.
    off_x = 0.5 * width / wl - 0.5
    off_y = 0.5 * h / hl - 0.5
    scale = (wl * hl) / (width * h)
    fx = _band_factors(width, wl, gamma, kx, values) * np.exp(2j * np.pi * kx * (off_x / width)) * scale
    fy = _band_factors(h, hl, gamma, ky, values) * np.exp(2j * np.pi * ky * (off_y / h))
    f = (fy[:, None] * fx[None, :])[:, :, None]
    g = np.zeros((hl, wl // 2 + 1, spectrum.shape[2]), dtype=np.complex128)
    # Two slices, not a gather of rows ``ky % h``: the band's non-negative rows and its negative
    # ones (|ky| < H_L / 2, so they never meet), multiplied in place; the same products, 4x cheaper.
    np.multiply(spectrum[: my + 1, : mx + 1], f[my:], out=g[: my + 1, : mx + 1])
    if my > 0:
        np.multiply(spectrum[h - my:, : mx + 1], f[:my], out=g[hl - my:, : mx + 1])
    return g


def spline_pyramid(spectrum: np.ndarray, width: int, gammas, *, values: bool = True,
                   workers: int | None = None) -> list[np.ndarray]:
    """Every level of the spline base, level 0 first.

    Parameters
    ----------
    spectrum : ndarray (H, W//2+1, C)
        Half spectrum of the level-0 texture (:func:`fourtex.preprocess.spectrum.dft2`).
    width : int
    gammas : sequence of float
        ``gamma_L`` per level (:func:`level_gammas`).
    values : bool
        True: the spline's values at the level's knots (what ``mip.exr`` stores);
        False: its B-spline coefficients.

    Returns
    -------
    list of ndarray (H_L, W_L, C) float64
    """
    h = spectrum.shape[0]
    out = []
    for L, (wl, hl) in enumerate(level_sizes(width, h)):
        g = _level_spectrum(spectrum, width, (hl, wl), gammas[L], values)
        out.append(irfft2_hwc(g, (hl, wl), workers=workers, overwrite=True))
    return out


def spline_coefficients(level: np.ndarray, *, workers: int | None = None) -> np.ndarray:
    """B-spline coefficients (H_L, W_L, C) float64 of a level stored as knot values (periodic, exact).

    Divides the level's DFT by ``V(xi_x) V(xi_y)``, ``V = (4 + 2 cos xi) / 6 >= 1/3``, so
    float32 storage of the values costs at most 9x its rounding in the coefficients.
    """
    lv = np.asarray(level, dtype=np.float64)
    hl, wl = lv.shape[:2]
    g = scipy.fft.rfft2(lv, axes=(0, 1), workers=_workers(workers))
    vx = _knot_transfer(2.0 * np.pi * np.arange(wl // 2 + 1) / wl)
    vy = _knot_transfer(2.0 * np.pi * np.arange(hl) / hl)
    g /= (vy[:, None] * vx[None, :])[:, :, None]
    return irfft2_hwc(g, (hl, wl), workers=workers, overwrite=True)


def band_image(coefs: np.ndarray, shape0: tuple[int, int], *, workers: int | None = None) -> np.ndarray:
    """The frequencies a level's spline holds at their own frequency (images excluded), at every level-0 texel.

    The spline ``sum_i c_i beta3(x - i)`` holds level frequency ``j`` (``|j|`` below the
    level's Nyquist limit) with amplitude ``C_j b(xi_j) / N_L`` per axis at
    ``xi_j``, i.e. at level-0 frequency ``k = j`` (``omega = xi / h``) after undoing the
    knots' phase ramp. For a level made by :func:`spline_pyramid` this is
    ``sum_k c_k R_L(k) e^{i omega_k u}`` over the band: what the filter's terms take as
    the base's content (docs/spline.md §1). Returns (H, W, C) float64.
    """
    h, w = shape0
    c = np.asarray(coefs, dtype=np.float64)
    hl, wl = c.shape[:2]
    g = scipy.fft.rfft2(c, axes=(0, 1), workers=_workers(workers))
    my, mx = band_limit(hl, 1.0), band_limit(wl, 1.0)
    ky = np.arange(-my, my + 1)
    kx = np.arange(0, mx + 1)
    bx = bspline_hat(2.0 * np.pi * kx / wl)
    by = bspline_hat(2.0 * np.pi * ky / hl)
    off_x = 0.5 * w / wl - 0.5
    off_y = 0.5 * h / hl - 0.5
    ramp = np.exp(-2j * np.pi * (ky[:, None] * (off_y / h) + kx[None, :] * (off_x / w)))
    f = np.zeros((h, w // 2 + 1, c.shape[2]), dtype=np.complex128)
    f[ky % h, : mx + 1] = g[ky % hl, : mx + 1] * (ramp * (by[:, None] * bx[None, :]) * (w * h) / (wl * hl))[:, :, None]
    return irfft2_hwc(f, (h, w), workers=workers, overwrite=True)


def spline_values(coefs: np.ndarray) -> np.ndarray:
    """Knot values of a periodic cubic spline from its coefficients: ``(1, 4, 1) / 6`` along each axis."""
    c = np.asarray(coefs, dtype=np.float64)
    c = (np.roll(c, 1, axis=1) + 4.0 * c + np.roll(c, -1, axis=1)) / 6.0
    return (np.roll(c, 1, axis=0) + 4.0 * c + np.roll(c, -1, axis=0)) / 6.0


# --------------------------------------------------------------------------- footprints -> base


@numba.njit(cache=True, inline="always")
def lod_map(length, shift, lmax):
    """Level of detail of a footprint axis ``length`` (of ``2 sigma J``, level-0 texels).

    ``log2(length) - shift`` above ``log2(length) = 2 shift``, ``log2(length) / 2``
    below (continuous at the joint), clamped to ``[0, lmax]``. ``shift = 0`` is the
    thesis's ``log2``; ``shift = 1`` reads level L for footprints of ``2^(L+1)`` texels,
    whose band then holds everything such a pixel still sees (docs/spline.md §2).
    """
    lg = math.log2(length)
    lod = lg * 0.5 if lg < 2.0 * shift else lg - shift
    return min(max(lod, 0.0), lmax)


@numba.njit(cache=True, inline="always")
def inverse_lod_map(lod, shift):
    """The axis length whose :func:`lod_map` is ``lod`` (unclamped inverse)."""
    if lod < shift:
        return 2.0 ** (2.0 * lod)
    return 2.0 ** (lod + shift)


@numba.njit(cache=True, inline="always")
def elongation_class(l1, l2):
    """``clamp(floor(log2(l1 / l2)), 0, ELONGATIONS - 1)``."""
    e = math.floor(math.log2(l1 / l2))
    return int(min(max(e, 0.0), ELONGATIONS - 1.0))


@numba.njit(cache=True)
def probe_config(l1, l2, ex, ey, shift, variances, anisotropy, max_probes, coef, weights):
    """The base a footprint reads: levels, blend and probes along the major axis.

    Parameters
    ----------
    l1, l2 : float
        Major and minor axis of the footprint of ``2 sigma J`` (level-0 texels, clamped
        to ``MIN_AXIS``), so the pixel's Gaussian has standard deviations ``l1 / 2`` and
        ``l2 / 2``.
    ex, ey : float
        Unit major-axis direction.
    shift : float
        The LOD map's shift (:func:`lod_map`).
    variances : ndarray (n_levels, 2)
        The levels' prefilter variances along x and y (:func:`level_variances`).
    anisotropy : float
        Elongation the probes take on: the minor axis is widened to ``l1 / anisotropy``
        before it picks the level.
    max_probes : int
        Most probes (1: an isotropic base read at one point).
    coef : ndarray (max_probes,), written
        Chebyshev coefficients of the probes' response (:func:`probe_response`).
    weights : ndarray (max_probes,), written
        The probes' weights (summing to 1; 0 past ``count``).

    Returns
    -------
    L0, L1, frac, count, spacing : int, int, float, int, float
        The two levels and the blend towards L1, the number of probes and their
        spacing along ``(ex, ey)`` (level-0 texels); probe ``i`` sits at
        ``(i - (count - 1) / 2) spacing``. ``coef[m]`` is the weight of
        ``cos(m x)``, ``x = spacing p / 2`` (``p`` the frequency along the major
        axis): odd ``m`` for an even count, even ``m`` for an odd one.
    """
    n_levels = variances.shape[0]
    lmax = float(n_levels - 1)
    l2w = max(l2, l1 / anisotropy)
    lod = lod_map(l2w, shift, lmax)
    L0 = int(math.floor(lod))
    if L0 > n_levels - 1:
        L0 = n_levels - 1
    L1 = min(L0 + 1, n_levels - 1)
    frac = lod - L0 if L1 != L0 else 0.0
    # The blended base's variance along the major axis (isotropic per axis of the level).
    v0 = variances[L0, 0] * ex * ex + variances[L0, 1] * ey * ey
    v1 = variances[L1, 0] * ex * ex + variances[L1, 1] * ey * ey
    vb = (1.0 - frac) * v0 + frac * v1
    a1 = 0.5 * l1
    extra = a1 * a1 - vb
    for m in range(max_probes):
        coef[m] = 0.0
        weights[m] = 0.0
    count = 1
    spacing = 0.0
    # The top level is one texel (the mean): probes along it change nothing. A non-finite
    # extra variance (a footprint of 1e300 texels squared) has no probes either.
    if extra > 0.0 and max_probes > 1 and vb > 0.0 and L0 < n_levels - 1 and extra < math.inf:
        half = PROBE_HALF_WIDTH * math.sqrt(extra)
        step = PROBE_SPACING * math.sqrt(vb)
        need = math.ceil(2.0 * half / step) + 1.0  # a float: huge ratios must not overflow an int
        count = int(min(float(max_probes), need))
        if count > 1:
            spacing = 2.0 * half / (count - 1)
    if count == 1:
        coef[0] = 1.0
        weights[0] = 1.0
        return L0, L1, frac, 1, 0.0
    # Gaussian weights exp(-t^2 / (2 extra)) at t = j spacing / 2, j = 2i - (count - 1): q^(j^2)
    # with q = exp(-spacing^2 / (8 extra)), by the recurrence q^((j+2)^2) = q^(j^2) q^(4j + 4).
    q = math.exp(-spacing * spacing / (8.0 * extra))
    j0 = 1 - count
    w = q ** (j0 * j0)
    step = q ** (4 * j0 + 4)
    q4 = q ** 8
    total = 0.0
    for i in range(count):
        weights[i] = w
        total += w
        w *= step
        step *= q4
    for i in range(count):
        weights[i] /= total
        coef[abs(2 * i - (count - 1))] += weights[i]
    return L0, L1, frac, count, spacing


@numba.njit(cache=True, inline="always")
def probe_response(coef, count, c):
    """``Q = sum_m coef[m] T_m(c)``, ``c = cos(spacing p / 2)``: the probes' response to a frequency.

    ``T_m`` are Chebyshev polynomials (``cos(m x) = T_m(cos x)``), run by the three-term
    recurrence, which is stable for ``|c| <= 1``. ``count`` probes use orders below it.
    """
    if count == 1:
        return coef[0]
    t_prev = 1.0
    t_cur = c
    q = coef[0] + coef[1] * c
    for m in range(2, count):
        t_next = 2.0 * c * t_cur - t_prev
        q += coef[m] * t_next
        t_prev = t_cur
        t_cur = t_next
    return q
