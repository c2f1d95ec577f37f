"""The bilinear ground truth by brute force, one pass (docs/design.md §7 ``reference``), and the reference's options.

Per pixel, the Gaussian pixel filter ``g(X) = exp(-|X|^2 / (2 sigma^2))`` is
integrated numerically: a screen-space grid over the window ``|a|, |b| <= 3 sigma``
(``window`` option) along the footprint's screen axes ``v1, v2``
(``X = a v1 + b v2``), each sample a bilinear level-0 lookup, weights ``g``,
normalised by their sum. With ``n_k`` samples along axis ``k`` (endpoints included)

    n_k = max(ceil(min_samples * density), ceil(2 window sigma l_k density / spacing) + 1)

so neighbouring samples are at most ``spacing / density`` (default 0.5) level-0
texels apart along both footprint axes and at least ``min_samples`` (8) across the
window; a grazing pixel gets thousands. There is no anisotropy clamp. A pixel whose
``n_1 n_2`` exceeds ``max_samples`` (default 65536) is sampled more coarsely (both
counts scaled down, never below ``min_samples``) and counted; the count is reported
through ``stats`` and a :class:`SampleCapWarning`.

A window whose major axis spans more than 1e15 texels (``HUGE_WINDOW``: no sub-texel
precision left for the grid) takes the footprint's exact limit instead. Its Gaussian
then covers the closed orbit of its line on the periodic texture a vast number of
times, evenly, so the limit is the **average along the line**: the uniform average over
the orbit, under the Gaussian across it (the minor axis). In Fourier terms only the
frequencies orthogonal to the line survive; they lie on the lattice line ``j (q, -p)``
of an orbit direction ``(p W, q H)`` (a convergent of the line's slope in periods), and
each such line is kept while ``sigma |J^T omega|`` of its first frequency is at most 9.
Each kept orbit is integrated on a grid like any pixel's (spacing, ``min_samples``,
``max_samples``); with none kept the limit is the texture mean, with several the mean
plus each line's deviation from it. Derivation and tests:
docs/ground-truths.md, "Footprints wider than the texture: the average along the line".

Sample positions come from the affine map ``u = u0 + J X`` by default. With
``exact=True`` they come from a caller-supplied ray caster instead, to measure the
affine approximation itself:

    ray_uv(index, dX, dY) -> (s, t)

* ``index`` : (M,) int64, row of the pixel in this call's ``s, t, J`` arrays
  (0..N-1); samples of one pixel are contiguous, pixels in increasing order.
* ``dX, dY`` : (M,) float64, the sample's screen offset from the pixel's own sample
  point, in pixels (X right, Y down) — i.e. the ray through
  ``pixel_position + (dX, dY)``.
* returns ``s, t`` : two (M,) float64 arrays of normalised texture coordinates of
  the surface hit (any real value; wrapped). Non-finite entries mean "no hit": that
  sample is dropped (the weights renormalise over the remaining samples; a pixel
  with no hits gets its centre lookup).

``ray_uv`` is called once per chunk of at most ``chunk_samples`` samples (default
2**20, about 100 MB of temporaries), so memory stays bounded.

:class:`ReferenceOptions` are the options of the registered ``reference`` filter (both
reconstructions; :mod:`fourtex.sampling.filters.truth` registers it), bounded so that
one pixel's work and memory stay finite (``MAX_*`` below).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from fractions import Fraction
from typing import NamedTuple

import numpy as np
from numba import njit

from fourtex._kernels.bilinear import bilerp_acc, tap4
from fourtex._kernels.simd import lane, zeros4
from fourtex._kernels.threads import for_row_blocks
from fourtex.sampling.filters.common import PackedLevels, check_coords, check_precision, check_sigma, pack_levels
from fourtex.sampling.filters.contract import FilterOptions, OptionError, option
from fourtex.sampling.footprint import footprint, wrap_unit

__all__ = ["sample_reference", "reference_pass", "reference_grid", "SampleCapWarning", "ReferenceOptions",
           "RECONSTRUCTIONS", "BILINEAR_TOLERANCE", "BILINEAR_REFINEMENTS", "BANDLIMITED_TOLERANCE",
           "MAX_DENSITY", "MAX_MIN_SAMPLES", "MAX_SAMPLES", "MAX_WINDOW", "MAX_CHUNK_SAMPLES", "MAX_REFINEMENTS",
           "MAX_LATTICE_GRID", "SPACING_RANGE"]

#: What the ground truth assumes between the texels (docs/ground-truths.md).
RECONSTRUCTIONS = ("bilinear", "bandlimited")
#: Default per-pixel agreement of successive bilinear estimates (linear light, max over channels).
BILINEAR_TOLERANCE = 1e-3
#: Default number of sample doublings after the first pair of bilinear estimates.
BILINEAR_REFINEMENTS = 2
#: Default bound on every band-limited pixel's error (absolute, linear light, per channel).
BANDLIMITED_TOLERANCE = 1e-6

# Bounds of the options (issue 23): each keeps one pixel's memory and time finite.
#: Largest ``density``: at least ``ceil(min_samples * density)`` samples per axis (1024 x 8
#: is already far past the default cap); the count must also fit an int64.
MAX_DENSITY = 1024.0
#: Largest ``min_samples`` per axis (its square must fit under ``max_samples``).
MAX_MIN_SAMPLES = 4096
#: Largest per-pixel cap ``max_samples``: 2^24 lookups, about 0.1 s and 128 MB of row
#: weights for one pixel (2^62 asked for exabytes). 256 times the default 65536.
MAX_SAMPLES = 1 << 24
#: Largest window half-width in sigmas: beyond 9 the Gaussian's weights are below
#: exp(-40.5) = 2.6e-18 of the centre's, under float64's resolution.
MAX_WINDOW = 9.0
#: Grid spacing range, level-0 texels: below 1e-6 texels a float32 lookup cannot tell
#: the samples apart; above 1e6 every pixel gets ``min_samples`` only.
SPACING_RANGE = (1e-6, 1e6)
#: Largest exact-mode chunk: about 100 bytes of temporaries per sample (400 MB).
MAX_CHUNK_SAMPLES = 1 << 22
#: Most sample doublings of the converged bilinear reference (each doubles the samples).
MAX_REFINEMENTS = 16
#: Largest upsampled lattice of the band-limited reference: 2^24 texels, 256 MB a channel
#: of complex FFT input.
MAX_LATTICE_GRID = 1 << 24
#: A window wider than this many texels has no sub-texel precision left for the grid: such a
#: pixel takes the footprint's exact limit instead (:func:`_line_limits`).
HUGE_WINDOW = 1e15
#: A lattice line of frequencies contributes while its Gaussian response exp(-a^2 / 2) is above
#: float64's resolution: a = sigma |J^T omega| <= 9 (exp(-40.5) = 2.6e-18).
_LINE_CUT = 9.0
#: Closed orbits longer than this (texels) are not integrated: the Gaussian along the line
#: (at least 1e15 / 6 texels wide) would no longer cover them evenly, and the line's
#: deviation from the mean is at most max|E| / (3 mu^2), mu = L / (sqrt(2) W H) >= 658 for
#: textures of up to 2^30 texels: under 8e-7 of the largest coefficient.
_MAX_ORBIT = 1e12
#: A line whose deviation from the mean is bounded by this fraction of the largest
#: coefficient (:func:`_line_bound`) is left out: the limit is the mean to that precision.
_LINE_NEGLIGIBLE = 1e-9
#: Terms of the bound's sum before its tail estimate.
_BOUND_TERMS = 4096
#: Options of one reconstruction only; the other refuses them when they differ from their defaults.
_BILINEAR_ONLY = ("density", "spacing", "min_samples", "max_samples", "window", "exact", "chunk_samples",
                  "refinements", "converge")
_BANDLIMITED_ONLY = ("max_grid", "method")


class SampleCapWarning(UserWarning):
    """Some reference pixels hit the per-pixel sample cap (see ``stats['capped']``)."""


@dataclass(frozen=True)
class ReferenceOptions(FilterOptions):
    """Options of the ``reference`` filter (docs/ground-truths.md; bounds above).

    Attributes
    ----------
    reconstruction : {"bilinear", "bandlimited"}
        What the truth assumes between the texels.
    tolerance : float > 0 or None
        Bilinear: agreement of successive estimates (None: BILINEAR_TOLERANCE).
        Band-limited: the error bound (None: BANDLIMITED_TOLERANCE).
    refinements : int in 0..MAX_REFINEMENTS
        Bilinear: most sample doublings after the first pair of estimates.
    converge : bool
        Bilinear: False runs the single grid of ``density`` only (no estimate).
    density : float in (0, MAX_DENSITY]
        Bilinear: multiplies the samples per axis (2 halves the spacing).
    spacing : float in SPACING_RANGE
        Bilinear: largest texture-space distance between neighbouring samples, texels.
    min_samples : int in 2..MAX_MIN_SAMPLES
        Bilinear: least samples across the window per axis (``min_samples**2 <= max_samples``).
    max_samples : int up to MAX_SAMPLES
        Bilinear: per-pixel cap on the grid's samples.
    window : float in (0, MAX_WINDOW]
        Bilinear: half-width of the square integration window in units of sigma.
    exact : bool
        Bilinear: place samples with the ``ray_uv`` hook instead of the affine map.
    chunk_samples : int in 1..MAX_CHUNK_SAMPLES
        Bilinear exact mode: most samples per ``ray_uv`` call.
    max_grid : int in 1..MAX_LATTICE_GRID
        Band-limited: largest upsampled lattice (texels) of the lattice route.
    method : {"auto", "spectral", "lattice"}
        Band-limited: the route per pixel.
    """

    reconstruction: str = option("bilinear", "choice", choices=RECONSTRUCTIONS)
    tolerance: float | None = option(None, "real", low=0.0, low_open=True, none=True)
    refinements: int = option(BILINEAR_REFINEMENTS, "int", low=0, high=MAX_REFINEMENTS)
    converge: bool = option(True, "bool")
    density: float = option(1.0, "real", low=0.0, low_open=True, high=MAX_DENSITY)
    spacing: float = option(0.5, "real", low=SPACING_RANGE[0], high=SPACING_RANGE[1])
    min_samples: int = option(8, "int", low=2, high=MAX_MIN_SAMPLES)
    max_samples: int = option(65536, "int", low=4, high=MAX_SAMPLES)
    window: float = option(3.0, "real", low=0.0, low_open=True, high=MAX_WINDOW)
    exact: bool = option(False, "bool")
    chunk_samples: int = option(1 << 20, "int", low=1, high=MAX_CHUNK_SAMPLES)
    max_grid: int = option(1 << 22, "int", low=1, high=MAX_LATTICE_GRID)
    method: str = option("auto", "choice", choices=("auto", "spectral", "lattice"))

    def validate(self) -> None:
        if self.max_samples < self.min_samples * self.min_samples:
            raise OptionError(f"option 'max_samples' must be >= min_samples**2 = {self.min_samples ** 2}, "
                              f"got {self.max_samples}", "max_samples")
        defaults = ReferenceOptions.__dataclass_fields__
        other = _BILINEAR_ONLY if self.reconstruction == "bandlimited" else _BANDLIMITED_ONLY
        bad = sorted(k for k in other if getattr(self, k) != defaults[k].default)
        if bad:
            mine = "bilinear" if self.reconstruction == "bandlimited" else "bandlimited"
            raise OptionError(f"option{'s' if len(bad) > 1 else ''} {', '.join(bad)} apply to "
                              f"reconstruction={mine!r} only", bad[0] if len(bad) == 1 else None)

    @property
    def bilinear_tolerance(self) -> float:
        return BILINEAR_TOLERANCE if self.tolerance is None else self.tolerance

    @property
    def bandlimited_tolerance(self) -> float:
        return BANDLIMITED_TOLERANCE if self.tolerance is None else self.tolerance


def reference_grid(J, *, sigma: float = 0.5, density: float = 1.0, spacing: float = 0.5,
                   min_samples: int = 8, max_samples: int = 65536, window: float = 3.0):
    """Grid sizes and axes of the reference integration for each pixel.

    Returns
    -------
    n1, n2 : ndarray (N,) int64
        Samples along ``v1`` and ``v2`` (after the cap).
    capped : ndarray (N,) bool
        Pixels whose ideal grid exceeded ``max_samples``.
    c1, c2 : ndarray (N, 2) float64
        Texture-space offset (level-0 texels) per pixel of screen offset along
        ``v1`` / ``v2`` (``J v1``, ``J v2``).
    v1, v2 : ndarray (N, 2) float64
        Screen-space grid axes.
    valid : ndarray (N,) bool
    """
    if not (density > 0 and np.isfinite(density)):
        raise ValueError(f"density must be positive, got {density!r}")
    if not (spacing > 0 and np.isfinite(spacing)):
        raise ValueError(f"spacing must be positive texels, got {spacing!r}")
    if int(min_samples) != min_samples or min_samples < 2:
        raise ValueError(f"min_samples must be an integer >= 2, got {min_samples!r}")
    if int(max_samples) != max_samples or max_samples < min_samples * min_samples:
        raise ValueError(f"max_samples must be an integer >= min_samples**2, got {max_samples!r}")
    if not (window > 0 and np.isfinite(window)):
        raise ValueError(f"window must be a positive number of sigmas, got {window!r}")
    J = np.asarray(J, dtype=np.float64)
    fp = footprint(J, n_levels=1)
    Jv = np.where(fp.valid[:, None, None], J, np.eye(2))
    c1 = np.einsum("nij,nj->ni", Jv, fp.v1)
    c2 = np.einsum("nij,nj->ni", Jv, fp.v2)
    nmin = math.ceil(min_samples * density)
    span = 2.0 * window * sigma * density / spacing  # window width over sample spacing
    # Lengths from the columns themselves: exact for what the kernel steps by.
    l1 = np.hypot(c1[:, 0], c1[:, 1])
    l2 = np.hypot(c2[:, 0], c2[:, 1])
    big = float(max_samples)  # anything above the cap is capped anyway
    n1 = np.maximum(nmin, np.ceil(np.minimum(l1 * span, big)) + 1).astype(np.int64)
    n2 = np.maximum(nmin, np.ceil(np.minimum(l2 * span, big)) + 1).astype(np.int64)
    capped = n1 * n2 > max_samples
    if capped.any():
        f = np.sqrt(max_samples / (n1[capped] * n2[capped]).astype(np.float64))
        m2 = np.maximum(min_samples, np.floor(n2[capped] * f)).astype(np.int64)
        m1 = np.maximum(min_samples, max_samples // m2).astype(np.int64)
        n1[capped], n2[capped] = np.minimum(m1, n1[capped]), np.minimum(m2, n2[capped])
    return n1, n2, capped, c1, c2, fp.v1, fp.v2, fp.valid


class _Constants(NamedTuple):
    """Texture size and one in the data dtype (float32 arithmetic stays float32).

    Attributes
    ----------
    width, height : data dtype
        Level-0 size, texels.
    one : data dtype
        1.0.
    """

    width: float
    height: float
    one: float


class _AffineGrid(NamedTuple):
    """Per-pixel integration grids of the affine reference (see :func:`reference_grid`).

    Attributes
    ----------
    u0, v0 : ndarray (N,) float64
        Pixel centre, level-0 texel coordinates (texel centres at integers).
    c1, c2 : ndarray (N, 2) float64
        Texture offset (level-0 texels) per pixel of screen offset along ``v1`` / ``v2``.
    n1, n2 : ndarray (N,) int64
        Samples along ``v1`` / ``v2`` (>= 2).
    ok : ndarray (N,) bool
        Pixels to integrate (others are left as they are).
    half : float
        Half-width of the window, pixels (``window * sigma``).
    sigma : float
        Pixel-filter standard deviation, pixels.
    """

    u0: np.ndarray
    v0: np.ndarray
    c1: np.ndarray
    c2: np.ndarray
    n1: np.ndarray
    n2: np.ndarray
    ok: np.ndarray
    half: float
    sigma: float


class _Samples(NamedTuple):
    """Exact-mode samples of consecutive pixels, in the data dtype.

    Attributes
    ----------
    x, y : ndarray (M,)
        Level-0 texel coordinates (non-finite: the ray missed).
    weights : ndarray (M,)
        Gaussian weights.
    seg : ndarray (K + 1,) int64
        Pixel k owns samples ``seg[k] : seg[k + 1]``.
    cx, cy : ndarray (K,)
        Pixel centres, read when every sample of a pixel missed.
    """

    x: np.ndarray
    y: np.ndarray
    weights: np.ndarray
    seg: np.ndarray
    cx: np.ndarray
    cy: np.ndarray


@njit(cache=True, inline="always")
def _split(x, n):
    """x (float64, any finite value) wrapped into [0, n): (integer texel, fraction)."""
    x = x - math.floor(x / n) * n
    if not (0.0 <= x < n):  # rounding for huge |x| (the sub-texel part is lost anyway)
        x = 0.0
    i = int(math.floor(x))
    return i, x - i


@njit(cache=True, inline="always")
def _window_weights(m, h, half, sigma, wa):
    """Gaussian weights of ``m`` samples ``h`` apart across ``[-half, half]`` into ``wa``
    (data dtype); returns their float64 sum."""
    wa_sum = 0.0
    for i in range(m):
        a = -half + i * h
        wa[i] = math.exp(-0.5 * (a / sigma) ** 2)
        wa_sum += wa[i]
    return wa_sum


@njit(cache=True, inline="always")
def _affine_row(tex, grid, n, b, wb, wa, cv):
    """One grid row of pixel ``n`` (screen offset ``b`` along v2, weight ``wb``): the
    per-channel sums of ``wb * wa[i] * bilerp`` along v1, in the data dtype."""
    data, W, H = tex.data, tex.widths[0], tex.heights[0]
    half = grid.half
    m1 = grid.n1[n]
    h1 = 2.0 * half / (m1 - 1)
    dx = h1 * grid.c1[n, 0]
    dy = h1 * grid.c1[n, 1]
    ix, fx = _split(grid.u0[n] + b * grid.c2[n, 0] - half * grid.c1[n, 0], W)
    iy, fy = _split(grid.v0[n] + b * grid.c2[n, 1] - half * grid.c1[n, 1], H)
    cv[0] = wb
    wbc = cv[0]
    sv = zeros4(wbc)
    for i in range(m1):
        qx = fx + i * dx
        qy = fy + i * dy
        qxf = math.floor(qx)
        qyf = math.floor(qy)
        cv[0] = qx - qxf
        cv[1] = qy - qyf
        sv += tap4(data, 0, W, H, ix + int(qxf), iy + int(qyf), cv[0], cv[1], wbc * wa[i])
    return lane(sv, 0), lane(sv, 1), lane(sv, 2), lane(sv, 3)


@njit(cache=True, nogil=True)
def _reference_affine(tex, grid, out):
    """Affine reference: out[n] = sum g(a,b) bilerp(u0 + a c1 + b c2) / sum g.

    tex a one-level PackedLevels; grid an `_AffineGrid`. Sample positions are always
    float64 (the ground truth must not depend on the precision option); bilinear
    weights, texel products and per-row sums use the data dtype, pixel totals float64.
    """
    data = tex.data
    cv = np.empty(4, dtype=data.dtype)
    wa = np.empty(64, dtype=data.dtype)
    C = out.shape[1]
    half, sigma = grid.half, grid.sigma
    for n in range(grid.u0.shape[0]):
        if not grid.ok[n]:
            continue
        m1 = grid.n1[n]
        m2 = grid.n2[n]
        if m1 > wa.shape[0]:
            wa = np.empty(2 * m1, dtype=data.dtype)
        wa_sum = _window_weights(m1, 2.0 * half / (m1 - 1), half, sigma, wa)
        h2 = 2.0 * half / (m2 - 1)
        t0 = t1 = t2 = t3 = 0.0
        wsum = 0.0
        for j in range(m2):
            b = -half + j * h2
            wb = math.exp(-0.5 * (b / sigma) ** 2)
            wsum += wb * wa_sum
            s0, s1, s2, s3 = _affine_row(tex, grid, n, b, wb, wa, cv)
            t0 += s0
            t1 += s1
            t2 += s2
            t3 += s3
        out[n, 0] = t0 / wsum
        if C > 1:
            out[n, 1] = t1 / wsum
        if C > 2:
            out[n, 2] = t2 / wsum
        if C > 3:
            out[n, 3] = t3 / wsum


@njit(cache=True)
def _accumulate_segments(tex, k, smp, out):
    """Per pixel k: out[k] = sum over samples seg[k]:seg[k+1] of w bilerp(x, y) / sum w.

    tex a one-level PackedLevels; k a `_Constants`; smp the `_Samples`. Samples with
    non-finite x or y are skipped; a pixel with none left reads (cx[k], cy[k]).
    """
    data, W, H = tex.data, tex.widths[0], tex.heights[0]
    C = data.shape[1]
    acc = np.zeros(C, dtype=data.dtype)
    for p in range(smp.seg.shape[0] - 1):
        for c in range(C):
            acc[c] = 0
        wsum = 0.0
        for m in range(smp.seg[p], smp.seg[p + 1]):
            if np.isfinite(smp.x[m]) and np.isfinite(smp.y[m]):
                bilerp_acc(data, 0, W, H, k.width, k.height, smp.x[m], smp.y[m], smp.weights[m], acc)
                wsum += smp.weights[m]
        if wsum > 0.0:
            for c in range(C):
                out[p, c] = acc[c] / wsum
        else:
            for c in range(C):
                acc[c] = 0
            bilerp_acc(data, 0, W, H, k.width, k.height, smp.cx[p], smp.cy[p], k.one, acc)
            for c in range(C):
                out[p, c] = acc[c]


def _texel_u(s, n):
    """Level-0 texel coordinate of wrapped s (float64), in [-0.5, n - 0.5]."""
    return wrap_unit(s) * n - 0.5


def sample_reference(texture, s, t, J, *, sigma: float = 0.5, precision: str = "float64", ray_uv=None,
                     stats: dict | None = None, **options) -> np.ndarray:
    """Brute-force Gaussian-filtered texture value per pixel: one grid of ``density`` (module docstring).

    The ``reference`` filter (:mod:`fourtex.sampling.filters.truth`) repeats this pass
    to converge; this is the single pass it starts from.

    Parameters
    ----------
    texture : fourtex.sampling.texture.Texture
    s, t : array_like (N,)
        Normalised coordinates of each pixel's centre sample (wrapped).
    J : array_like (N, 2, 2)
        Footprint Jacobians (level-0 texels per pixel); set the grid, and in affine
        mode the sample positions.
    sigma : float
        Pixel-filter standard deviation in pixels.
    precision : {"float64", "float32"}
        Arithmetic of the lookups and sums.
    ray_uv : callable, required when ``exact``
        ``ray_uv(index, dX, dY) -> (s, t)``; contract in the module docstring.
    stats : dict, optional
        Filled in place (:func:`reference_pass`).
    **options
        :class:`ReferenceOptions` of the bilinear reconstruction (``density``,
        ``spacing``, ``min_samples``, ``max_samples``, ``window``, ``exact``,
        ``chunk_samples``).

    Returns
    -------
    ndarray (N, C) float64; rows with non-finite s, t or J are 0.
    """
    check_precision(precision)
    sigma = check_sigma(sigma)
    s, t, J = check_coords(s, t, J)
    opts = ReferenceOptions.parse(options)
    if opts.reconstruction != "bilinear":
        raise OptionError("sample_reference is the bilinear reconstruction; use the 'reference' filter",
                          "reconstruction")
    return reference_pass(texture, s, t, J, opts, sigma=sigma, precision=precision, ray_uv=ray_uv, stats=stats)


def reference_pass(texture, s, t, J, opts: ReferenceOptions, *, sigma: float, precision: str,
                   grid: tuple[float, int] | None = None, ray_uv=None, stats: dict | None = None) -> np.ndarray:
    """One grid pass of the bilinear reference on validated inputs (float64 ``s, t`` (N,), ``J`` (N, 2, 2)).

    ``grid = (density, max_samples)`` overrides the options' (the converged reference's
    coarser and finer passes, which may go past the options' bounds). ``stats``, when
    given, is filled with ``pixels`` (valid rows), ``capped`` (pixels that hit the cap),
    ``samples`` (total lookups), ``max_samples_per_pixel``, ``misses`` (exact mode:
    samples whose ray missed), and
    the (N,) bool arrays ``valid`` and ``capped_rows``.
    """
    dtype = check_precision(precision)
    density, max_samples = (opts.density, opts.max_samples) if grid is None else grid
    if opts.exact and not callable(ray_uv):
        raise ValueError("exact=True needs ray_uv, a callable ray_uv(index, dX, dY) -> (s, t)")
    n1, n2, capped, c1, c2, v1, v2, ok = reference_grid(
        J, sigma=sigma, density=density, spacing=opts.spacing, min_samples=opts.min_samples,
        max_samples=max_samples, window=opts.window)
    ok &= np.isfinite(s) & np.isfinite(t)
    capped &= ok
    H, W, C = texture.pixels.shape
    u0 = np.where(ok, _texel_u(s, W), 0.0)
    v0 = np.where(ok, _texel_u(t, H), 0.0)
    N = s.shape[0]
    out = np.zeros((N, C), dtype=dtype)
    half = opts.window * sigma
    misses = 0
    counts = n1 * n2
    if not opts.exact:
        # A window wider than HUGE_WINDOW texels has no sub-texel precision left for the
        # grid; such a pixel takes its exact limit, the average along its line.
        huge = ok & (np.maximum(np.abs(c1).max(axis=1), np.abs(c2).max(axis=1)) * half > HUGE_WINDOW)
        todo = ok & ~huge

        tex4 = pack_levels([texture.pixels], dtype, lanes=4)  # tap4 reads 4-lane texels

        def run(a, b):
            grid = _AffineGrid(u0[a:b], v0[a:b], c1[a:b], c2[a:b], n1[a:b], n2[a:b], todo[a:b], half, sigma)
            _reference_affine(tex4, grid, out[a:b])

        for_row_blocks(run, N)
        if huge.any():
            rows = np.flatnonzero(huge)
            grid = _AffineGrid(u0, v0, c1, c2, n1, n2, huge, half, sigma)
            out[rows], counts[rows], capped[rows] = _line_limits(texture, tex4, grid, rows, opts, density=density,
                                                                 max_samples=max_samples)
    else:
        data = np.ascontiguousarray(texture.pixels.reshape(-1, C), dtype=dtype)
        tex = PackedLevels(data, np.array([0, H * W], np.int64), np.array([W], np.int64), np.array([H], np.int64))
        grid = _AffineGrid(u0, v0, c1, c2, n1, n2, ok, half, sigma)
        misses = _reference_exact(tex, grid, v1, v2, ray_uv, opts.chunk_samples, out)
    _report(stats, ok, capped, counts, misses, max_samples)
    return out.astype(np.float64)


# --------------------------------------------------------------------------- the line limit (issue 23)


class _Orbits(NamedTuple):
    """Closed-orbit grids of the line limit, one row per (pixel, line) (:func:`_line_limits`).

    Attributes
    ----------
    u0, v0 : ndarray (M,) float64
        The pixel's centre, level-0 texel coordinates.
    ax, ay : ndarray (M,) float64
        Texture step between neighbouring samples along the orbit (texels): its period
        over the sample count.
    bx, by : ndarray (M,) float64
        Texture offset across the line per pixel of screen offset (``|J^T w| w``, ``w``
        the line's unit normal).
    na, nb : ndarray (M,) int64
        Samples along the orbit (uniform weights) and across it (Gaussian weights).
    half : float
        Half-width of the window across the line, pixels (``window * sigma``).
    sigma : float
        Pixel-filter standard deviation, pixels.
    """

    u0: np.ndarray
    v0: np.ndarray
    ax: np.ndarray
    ay: np.ndarray
    bx: np.ndarray
    by: np.ndarray
    na: np.ndarray
    nb: np.ndarray
    half: float
    sigma: float


@njit(cache=True, nogil=True)
def _orbit_kernel(tex, orb, out):
    """out[k] = sum over the grid of g(b) bilerp(u0 + i a + b (bx, by)) / sum g: the Gaussian
    across the line times the uniform average along its closed orbit (row ``k`` of ``orb``)."""
    data, W, H = tex.data, tex.widths[0], tex.heights[0]
    C = out.shape[1]
    cv = np.empty(3, dtype=data.dtype)
    for k in range(orb.u0.shape[0]):
        na = orb.na[k]
        nb = orb.nb[k]
        hb = 2.0 * orb.half / (nb - 1)
        t0 = t1 = t2 = t3 = 0.0
        wsum = 0.0
        for j in range(nb):
            b = -orb.half + j * hb
            wb = math.exp(-0.5 * (b / orb.sigma) ** 2)
            wsum += wb * na
            ix, fx = _split(orb.u0[k] + b * orb.bx[k], W)
            iy, fy = _split(orb.v0[k] + b * orb.by[k], H)
            cv[0] = wb
            wbc = cv[0]
            sv = zeros4(wbc)
            for i in range(na):
                qx = fx + i * orb.ax[k]
                qy = fy + i * orb.ay[k]
                qxf = math.floor(qx)
                qyf = math.floor(qy)
                cv[1] = qx - qxf
                cv[2] = qy - qyf
                sv += tap4(data, 0, W, H, ix + int(qxf), iy + int(qyf), cv[1], cv[2], wbc)
            t0 += lane(sv, 0)
            t1 += lane(sv, 1)
            t2 += lane(sv, 2)
            t3 += lane(sv, 3)
        out[k, 0] = t0 / wsum
        if C > 1:
            out[k, 1] = t1 / wsum
        if C > 2:
            out[k, 2] = t2 / wsum
        if C > 3:
            out[k, 3] = t3 / wsum


def _convergents(x: float, y: float):
    """Coprime ``(p, q)``, ``p >= 0``, with ``(p, q)`` ever closer to parallel to ``(x, y)`` (not both 0):
    the convergents of the continued fraction of the float64 slope, exact (integer arithmetic)."""
    swap = abs(y) > abs(x)
    r = Fraction(x / y) if swap else Fraction(y / x)  # |r| <= 1, exactly the float's value
    n, d = r.numerator, r.denominator
    h0, h1, k0, k1 = 0, 1, 1, 0  # h_{-2}, h_{-1}, k_{-2}, k_{-1}
    while d:
        a, (n, d) = n // d, (d, n % d)
        h0, h1 = h1, a * h1 + h0
        k0, k1 = k1, a * k1 + k0
        p, q = (h1, k1) if swap else (k1, h1)  # k > 0: p >= 0 when not swapped
        if p < 0 or (p == 0 and q < 0):
            p, q = -p, -q
        yield p, q


def _lines(c1, c2, W, H, sigma):
    """The lattice lines of frequencies a pixel whose major axis is huge still passes.

    ``c1, c2`` (2,) are ``J v1``, ``J v2`` (texels per pixel). A frequency ``omega`` is
    attenuated by ``exp(-sigma^2 |J^T omega|^2 / 2)``, ``|J^T omega|^2 = (c1 . omega)^2 +
    (c2 . omega)^2``; along a huge ``c1`` only frequencies (nearly) orthogonal to it
    survive, which lie on the line ``j m0`` of one primitive ``m0 = (q, -p)`` per closed
    orbit direction ``(p W, q H)`` of the line (docs/ground-truths.md). Returns
    ``[(p, q, a)]`` for the convergent directions whose ``a = sigma |J^T omega_m0|`` is at
    most _LINE_CUT, whose orbit is at most _MAX_ORBIT texels long and whose deviation from
    the mean is not negligible (:func:`_line_bound`).
    """
    l1, l2 = math.hypot(c1[0], c1[1]), math.hypot(c2[0], c2[1])
    e = (float(c1[0]) / l1, float(c1[1]) / l1)
    f = (float(c2[0]) / l2, float(c2[1]) / l2) if l2 > 0 else (0.0, 0.0)
    out = []
    for p, q in _convergents(e[0] / W, e[1] / H):
        if math.hypot(p * W, q * H) > _MAX_ORBIT:
            break
        ox, oy = 2.0 * math.pi * q / W, -2.0 * math.pi * p / H
        # Lengths times unit-vector products: a huge axis gives inf (the line is gone), never NaN.
        a = sigma * math.hypot(l1 * (e[0] * ox + e[1] * oy), l2 * (f[0] * ox + f[1] * oy))
        if a <= _LINE_CUT and _line_bound(p, q, W, H, a) > _LINE_NEGLIGIBLE:
            out.append((p, q, a))
    return out


def _line_bound(p: int, q: int, W: int, H: int, a: float) -> float:
    """Bound on a line's deviation from the mean, in units of the largest non-DC coefficient.

    The bilinear reconstruction's coefficient at frequency index ``m`` is the DFT's
    (of ``m`` modulo the size) times the tent's response ``T(mx / W) T(my / H)``,
    ``T(x) = sinc^2(x)`` (0 at every non-zero integer, so the DC's aliases vanish); under
    the Gaussian the line's terms ``j (q, -p)`` are also attenuated by ``exp(-(a j)^2 / 2)``.
    Returns ``2 sum_{j >= 1} T(j q / W) T(j p / H) exp(-(a j)^2 / 2)``: the first
    ``n`` = _BOUND_TERMS terms, plus ``2 exp(-(a n)^2 / 2) / (pi^2 mu^2 n)`` for the rest
    (``T(x) <= 1 / (pi x)^2``, ``mu = max(|q| / W, |p| / H)``).
    """
    n = _BOUND_TERMS
    j = np.arange(1, n + 1, dtype=np.float64)
    terms = np.sinc(j * q / W) ** 2 * np.sinc(j * p / H) ** 2 * np.exp(-0.5 * (a * j) ** 2)
    mu = max(abs(q) / W, abs(p) / H)
    return float(2.0 * terms.sum() + 2.0 * math.exp(-0.5 * (a * n) ** 2) / (math.pi ** 2 * mu * mu * n))


def _line_limits(texture, tex4, grid: _AffineGrid, rows, opts: ReferenceOptions, *, density: float,
                 max_samples: int):
    """The huge pixels ``rows`` of ``grid``: their exact limit, sample counts and capped flags (module docstring).

    A window whose major axis spans more than HUGE_WINDOW texels covers its line's closed
    orbit a vast number of times, evenly: the Gaussian along the line becomes the uniform
    average over the orbit, and what remains is the Gaussian across it (:func:`_lines`).
    Each surviving line is integrated on a grid like any pixel's (``spacing / density``
    apart, ``min_samples`` at least, capped at ``max_samples``), across it to MAX_WINDOW
    sigmas (the untruncated Gaussian to float64 precision); with none the limit is the
    texture mean, with several the mean plus each line's deviation from it.

    Returns ``values`` (K, C) in the data dtype, ``counts`` (K,) int64 and ``capped`` (K,) bool.
    """
    H, W, C = texture.pixels.shape
    u0, v0, c1, c2, sigma = grid.u0, grid.v0, grid.c1, grid.c2, grid.sigma
    mean = texture.pixels.reshape(-1, C).mean(axis=0)
    nmin = math.ceil(opts.min_samples * density)
    # The Gaussian across the line to MAX_WINDOW sigmas, its weight beyond under float64's
    # resolution: the exact limit, consistent with the cut on its lines (_LINE_CUT), whatever
    # ``window`` truncates the grids of ordinary pixels to.
    half = MAX_WINDOW * sigma
    span = 2.0 * half * density / opts.spacing
    grid, owner = [], []
    for k, n in enumerate(rows):
        for p, q, _ in _lines(c1[n], c2[n], W, H, sigma):
            L = math.hypot(p * W, q * H)
            ox, oy = 2.0 * math.pi * q / W, -2.0 * math.pi * p / H
            norm = math.hypot(ox, oy)
            wx, wy = ox / norm, oy / norm  # the orbit's unit normal
            across = math.hypot(c1[n, 0] * wx + c1[n, 1] * wy, c2[n, 0] * wx + c2[n, 1] * wy)
            na = max(nmin, math.ceil(L * density / opts.spacing))
            nb = max(nmin, math.ceil(min(across * span, float(max_samples))) + 1)
            capped = na * nb > max_samples
            if capped:
                f = math.sqrt(max_samples / (na * nb))
                mb = max(opts.min_samples, math.floor(nb * f))
                na, nb = min(max(opts.min_samples, max_samples // mb), na), min(mb, nb)
            grid.append((u0[n], v0[n], p * W / na, q * H / na, across * wx, across * wy, na, nb, capped))
            owner.append(k)
    K = len(rows)
    values = np.repeat(mean[None, :], K, axis=0).astype(tex4.data.dtype)
    counts = np.zeros(K, np.int64)
    capped = np.zeros(K, bool)
    if not grid:
        return values, counts, capped
    cols = list(zip(*grid, strict=True))
    orb = _Orbits(*(np.array(c, dtype=np.float64) for c in cols[:6]), np.array(cols[6], np.int64),
                  np.array(cols[7], np.int64), half, sigma)
    res = np.zeros((len(grid), C), dtype=tex4.data.dtype)

    def run(a, b):
        _orbit_kernel(tex4, _Orbits(*(x[a:b] for x in orb[:8]), half, sigma), res[a:b])

    for_row_blocks(run, len(grid))
    owner = np.array(owner)
    np.add.at(counts, owner, orb.na * orb.nb)
    np.logical_or.at(capped, owner, np.array(cols[8], bool))
    lines = np.bincount(owner, minlength=K)
    one = lines == 1
    values[owner[one[owner]]] = res[one[owner]]
    for k in np.flatnonzero(lines > 1):  # several lines: the mean plus each one's deviation
        values[k] = mean + (res[owner == k] - mean).sum(axis=0)
    return values, counts, capped


def _report(stats, ok, capped, counts, misses, max_samples):
    """Fill ``stats`` (when given) and warn when pixels hit the cap (``counts``: samples per pixel)."""
    n_capped = int(capped.sum())
    counts = np.where(ok, counts, 0)
    if stats is not None:
        stats.update(pixels=int(ok.sum()), capped=n_capped, samples=int(counts.sum()),
                     max_samples_per_pixel=int(counts.max(initial=0)), misses=int(misses), valid=ok,
                     capped_rows=capped)
    if n_capped:
        warnings.warn(f"reference: {n_capped} of {int(ok.sum())} pixels hit the cap of "
                      f"{max_samples} samples and were sampled more coarsely",
                      SampleCapWarning, stacklevel=3)


def _reference_exact(tex, grid, v1, v2, ray_uv, chunk_samples, out):
    """Exact-ray reference of the ``grid.ok`` pixels in chunks of at most ``chunk_samples``
    samples (``grid``: sample counts, window and centres; ``v1, v2`` (N, 2) its screen
    axes); returns the number of missed samples."""
    W, H = int(tex.widths[0]), int(tex.heights[0])
    dtype = tex.data.dtype.type
    consts = _Constants(dtype(W), dtype(H), dtype(1.0))
    idx_ok = np.flatnonzero(grid.ok)
    counts = (grid.n1 * grid.n2)[idx_ok]
    misses = 0
    start = 0
    while start < idx_ok.size:
        # Greedy chunk: as many pixels as fit in chunk_samples (at least one).
        csum = np.cumsum(counts[start:])
        stop = start + max(1, int(np.searchsorted(csum, chunk_samples, side="right")))
        pix = idx_ok[start:stop]
        seg, rep, wts, dX, dY = _chunk_samples(grid, v1, v2, pix, counts[start:stop])
        x, y, missed = _ray_hits(ray_uv, pix[rep].astype(np.int64), dX, dY, W, H)
        misses += missed
        res = np.zeros((pix.size, tex.data.shape[1]), dtype=dtype)
        smp = _Samples(x.astype(dtype), y.astype(dtype), wts.astype(dtype), seg, grid.u0[pix].astype(dtype),
                       grid.v0[pix].astype(dtype))
        _accumulate_segments(tex, consts, smp, res)
        out[pix] = res
        start = stop
    return misses


def _chunk_samples(grid, v1, v2, pix, cnt):
    """The grid samples of pixels ``pix`` (``cnt`` each, v1 fastest).

    Returns ``seg`` (pixel k owns samples ``seg[k] : seg[k + 1]``), ``rep`` (each
    sample's position in ``pix``), the Gaussian weights and the screen offsets dX, dY.
    """
    half = grid.half
    seg = np.zeros(pix.size + 1, dtype=np.int64)
    seg[1:] = np.cumsum(cnt)
    rep = np.repeat(np.arange(pix.size), cnt)
    k = np.arange(seg[-1]) - seg[rep]
    m1 = grid.n1[pix][rep]
    m2 = grid.n2[pix][rep]
    i = k % m1
    j = k // m1
    a = -half + i * (2.0 * half / (m1 - 1))
    b = -half + j * (2.0 * half / (m2 - 1))
    wts = np.exp(-0.5 * (a * a + b * b) / (grid.sigma * grid.sigma))
    vp1, vp2 = v1[pix][rep], v2[pix][rep]
    return seg, rep, wts, a * vp1[:, 0] + b * vp2[:, 0], a * vp1[:, 1] + b * vp2[:, 1]


def _ray_hits(ray_uv, index, dX, dY, W, H):
    """Level-0 texel coordinates ``x, y`` of the rays' hits (NaN where a ray missed) and
    the number of misses."""
    ss, tt = ray_uv(index, dX, dY)
    ss = np.asarray(ss, dtype=np.float64)
    tt = np.asarray(tt, dtype=np.float64)
    if ss.shape != dX.shape or tt.shape != dX.shape:
        raise ValueError(f"ray_uv must return two arrays of shape {dX.shape}, "
                         f"got {ss.shape} and {tt.shape}")
    hit = np.isfinite(ss) & np.isfinite(tt)
    x = np.where(hit, _texel_u(ss, W), np.nan)
    y = np.where(hit, _texel_u(tt, H), np.nan)
    return x, y, int((~hit).sum())

