"""The band-limited ground truth: the trigonometric interpolant under the Gaussian pixel filter.

``reference`` with ``reconstruction="bandlimited"`` (docs/ground-truths.md). The texture
is its trigonometric interpolant with the symmetric Nyquist split (docs/design.md §1):

    T(u, v) = sum_k E_k exp(i omega_k . (u, v)),   E_k = w_kx w_ky F_k / (W H),

over the extended grid ``kx in [-floor(W/2), floor(W/2)]`` (likewise ky), ``w = 1/2`` at
both ends of an even axis. Under the affine footprint map and the Gaussian pixel
filter each term is attenuated by exactly ``S_k = exp(-(sigma^2/2)|J^T omega_k|^2)``
(docs/design.md §2), so the truth is ``sum_k E_k S_k exp(i omega_k . u0)``. Each pixel
evaluates it by whichever of two exact methods is cheaper for its footprint, both with
a rigorous error bound ``<= tolerance`` (absolute, per channel, linear light):

* **spectral** (best for large footprints, where few frequencies survive): the sum itself
  over the frequencies with ``(sigma^2/2)|J^T omega|^2 <= L``, ``L = ln(A / tolerance)``,
  ``A = max_c sum_{k != 0} |E_k|``. Every omitted term has ``S_k < exp(-L)``, so the error
  is at most ``exp(-L) A_c <= tolerance``. Cost: the frequencies inside that ellipse,
  about ``L W H / (2 pi sigma^2 |det J|)``
  (every frequency when magnifying).
* **lattice** (best for footprints of a few texels): the texture's exact interpolant
  values on a grid ``P`` times finer than the texels (FFT zero-padding of the split
  spectrum, ``P`` in 1, 2, 4, 8, at most ``max_grid`` texels), summed with the texture-
  space Gaussian weights ``exp(-|x - u0|_M^2 / 2)`` (``|y|_M = |J^-1 y| / sigma``) over
  the lattice points with ``|x - u0|_M <= w`` and normalised by the weights' sum. By
  Poisson summation each term's discrete response differs from ``S_k`` by at most
  ``e = (2 tau + alpha_max + alpha_0) / (1 - tau - alpha_0)`` with the aliasing sums
  ``alpha_max = sum_{r>=1} 8 r exp(-sigma^2 l2^2 (2 pi P r - pi sqrt 2)^2 / 2)``,
  ``alpha_0`` the same without the ``pi sqrt 2`` (``l2`` the footprint's minor axis),
  and the truncated tail ``tau = exp(-(w - 2 rho)^2 / 2) + rho sqrt(pi/2) erfc((w - 2
  rho) / sqrt 2)``, ``rho = sqrt(2) / (2 P sigma l2)`` (half a fine cell's diagonal in
  Mahalanobis units). The error is at most ``e A_c``; ``P`` and ``w`` are the smallest
  that make it ``<= tolerance``. Cost: about ``pi w^2 sigma^2 |det J| P^2`` lattice reads.

No third-party NUFFT is needed: the lattice route reads precomputed samples (no
interpolation) and the spectral route skips every negligible frequency; measured
(contended 2-core machine) about 17 million lattice reads or terms per second against
about 1 million points per second for a type-2 NUFFT (finufft) at 1e-9, which would
also need the screen-space quadrature's ~300 points per pixel (docs/choices.md). The
bound is the reported error estimate of every pixel (``stats``); round-off (about 1e-15
of ``A``) is not included.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit
from scipy.special import erfc

from fourtex._kernels.threads import for_row_blocks
from fourtex.sampling.filters.common import check_coords, check_sigma
from fourtex.sampling.footprint import wrap_unit

__all__ = ["sample_bandlimited", "bandlimited_pass", "split_spectrum", "lattice_bound", "LATTICE_FACTORS",
           "DEFAULT_TOLERANCE"]

#: Default bound on the error of every pixel (absolute, linear light, per channel).
DEFAULT_TOLERANCE = 1e-6
#: Upsampling factors of the lattice route (powers of two, so texel centres stay lattice points).
LATTICE_FACTORS = (1, 2, 4, 8)
#: Largest upsampled grid (texels per channel) the lattice route builds: 2^22 = 32 MB a channel.
MAX_GRID = 1 << 22
#: A spectral term costs about this many lattice reads (an exp and a complex multiply-add
#: against an exp and a read), measured on the sample scenes.
TERM_COST = 1.5


def _extended_axis(n: int):
    """Frequencies ``-floor(n/2) .. floor(n/2)`` and their split weights (1/2 at both ends when even)."""
    k = np.arange(-(n // 2), n // 2 + 1)
    wt = np.ones(k.size)
    if n % 2 == 0:
        wt[0] = wt[-1] = 0.5
    return k, wt


def split_spectrum(pixels: np.ndarray) -> np.ndarray:
    """``E[ky + H//2, kx + W//2, c]`` (complex128): the interpolant's coefficients, Nyquist split.

    Shape ``(2 (H//2) + 1, 2 (W//2) + 1, C)``: an even axis gets one extra row/column
    (``+N/2`` beside ``-N/2``, each with half the DFT coefficient).
    """
    h, w, _ = pixels.shape
    F = np.fft.fft2(pixels, axes=(0, 1)) / (w * h)
    kx, wx = _extended_axis(w)
    ky, wy = _extended_axis(h)
    return F[(ky % h)[:, None], (kx % w)[None, :], :] * (wy[:, None] * wx[None, :])[:, :, None]


class _Spectrum:
    """What one texture's band-limited evaluation needs, built once and cached on the texture
    (:meth:`fourtex.sampling.texture.Texture.derived`)."""

    def __init__(self, pixels: np.ndarray):
        self.h, self.w, self.c = pixels.shape
        E = split_spectrum(pixels)
        self.re = np.ascontiguousarray(E.real)
        self.im = np.ascontiguousarray(E.imag)
        mag = np.abs(E)
        mag[self.h // 2, self.w // 2] = 0.0  # DC is exact in both routes
        self.abs_sum = mag.sum(axis=(0, 1))  # A_c: bounds |T - mean| and every error
        self.dc = E[self.h // 2, self.w // 2].real.copy()
        self._E = E
        self._grids: dict[int, np.ndarray] = {}

    def grid(self, p: int) -> np.ndarray:
        """The interpolant at every ``1/p`` texel, ``(p H, p W, C)`` float64 (exact up to FFT round-off)."""
        g = self._grids.get(p)
        if g is None:
            if p == 1:
                raise AssertionError("grid(1) is the texture itself")
            h, w = self.h, self.w
            hp, wp = p * h, p * w
            full = np.zeros((hp, wp, self.c), dtype=np.complex128)
            kx, _ = _extended_axis(w)
            ky, _ = _extended_axis(h)
            # p >= 2: +N/2 and -N/2 are distinct frequencies of the finer grid.
            full[(ky % hp)[:, None], (kx % wp)[None, :], :] = self._E
            g = np.ascontiguousarray(np.fft.ifft2(full, axes=(0, 1)).real * (wp * hp))
            self._grids[p] = g
        return g


def _spectrum_of(texture) -> _Spectrum:
    return texture.derived(("bandlimited-spectrum",), lambda: _Spectrum(np.asarray(texture.pixels, dtype=np.float64)))


# --------------------------------------------------------------------------- bounds


def _aliasing(sl2, p, shift):
    """``sum_{r>=1} 8 r exp(-(sigma l2)^2 (2 pi p r - shift)^2 / 2)`` (N,), ``sl2 = sigma l2``."""
    total = np.zeros_like(sl2)
    for r in range(1, 8):  # r >= 8 adds < 1e-300 whenever r = 1 is below 1e-5
        x = np.maximum(2 * np.pi * p * r - shift, 0.0)
        total += 8 * r * np.exp(-0.5 * (sl2 * x) ** 2)
    return total


def _tail(w, rho):
    """Relative Gaussian mass of the lattice points beyond Mahalanobis radius ``w`` (module docstring)."""
    z = np.maximum(w - 2 * rho, 0.0)
    return np.exp(-0.5 * z * z) + rho * math.sqrt(math.pi / 2) * erfc(z / math.sqrt(2))


def lattice_bound(sl2, p, w):
    """Per-term bound ``e`` on ``|Q_k - S_k|`` of the lattice route (module docstring).

    Parameters
    ----------
    sl2 : ndarray (N,)
        ``sigma * l2``: the pixel filter times the footprint's minor axis (texels).
    p : int
        Upsampling factor of the lattice (points per texel along each axis).
    w : ndarray (N,) or float
        Truncation radius in Mahalanobis units.

    Returns
    -------
    ndarray (N,): ``inf`` where the bound does not apply (``w <= 2 rho`` or the
    denominator is not positive).
    """
    sl2 = np.asarray(sl2, dtype=np.float64)
    w = np.asarray(w, dtype=np.float64)
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        rho = math.sqrt(2) / (2 * p) / sl2
        tau = _tail(w, rho)
        a_max = _aliasing(sl2, p, math.pi * math.sqrt(2))
        a_0 = _aliasing(sl2, p, 0.0)
        den = 1 - tau - a_0
        e = (2 * tau + a_max + a_0) / den
    return np.where((den > 0) & (w > 2 * rho) & np.isfinite(e), e, np.inf)


def _lattice_radius(sl2, p, target):
    """Smallest radius (steps of 1/8) with tail <= target/4, at most 40; (N,)."""
    rho = math.sqrt(2) / (2 * p) / sl2
    w = 2 * rho + math.sqrt(2 * math.log(4.0 / target))
    for _ in range(64):
        bad = _tail(w, rho) > target / 4
        if not bad.any():
            break
        w = np.where(bad, w + 0.125, w)
    return np.minimum(w, 40.0)


# --------------------------------------------------------------------------- kernels


class _Coefficients(NamedTuple):
    """The split spectrum as the spectral kernel reads it.

    Attributes
    ----------
    re, im : ndarray (2 (H//2) + 1, 2 (W//2) + 1, C) float64
        Real and imaginary parts of ``E`` (:func:`split_spectrum`).
    dc : ndarray (C,) float64
        The mean.
    width, height : int
        Level-0 size, texels.
    """

    re: np.ndarray
    im: np.ndarray
    dc: np.ndarray
    width: int
    height: int


class _Forms(NamedTuple):
    """Per-pixel inputs of the spectral kernel, all (N,) float64.

    Attributes
    ----------
    u, v : level-0 texel coordinates of the pixel centre, wrapped.
    m11, m12, m22 : the scaled quadratic form ``q = m11 kx^2 + 2 m12 kx ky + m22 ky^2``
        of ``|J^T omega|^2`` in frequency-index units.
    s2 : its scale (``(sigma^2 / 2)`` times the squared power of two; may be inf).
    lcut : only frequencies with ``q <= lcut`` are visited.
    """

    u: np.ndarray
    v: np.ndarray
    m11: np.ndarray
    m12: np.ndarray
    m22: np.ndarray
    s2: np.ndarray
    lcut: np.ndarray


class _Lattice(NamedTuple):
    """The interpolant on a lattice ``p`` times finer than the texels.

    Attributes
    ----------
    grid : ndarray (gh * gw, C) float64
        Its values, row-major.
    gw, gh : int
        Lattice size.
    """

    grid: np.ndarray
    gw: int
    gh: int


class _Ellipses(NamedTuple):
    """Per-pixel inputs of the lattice kernel, all (N,).

    Attributes
    ----------
    uu, vv : float64, the pixel centre in fine-lattice units (wrapped).
    ia, ib, ic : float64, the inverse covariance ``[[ia, ib], [ib, ic]]`` in fine-lattice units.
    rad : float64, the truncation radius in Mahalanobis units.
    ok : bool, rows to evaluate.
    """

    uu: np.ndarray
    vv: np.ndarray
    ia: np.ndarray
    ib: np.ndarray
    ic: np.ndarray
    rad: np.ndarray
    ok: np.ndarray


@njit(cache=True, nogil=True)
def _spectral_kernel(co, fm, out):
    """out[n] = DC + sum over the half plane of 2 Re(E_k S_k e^{i phi}), S_k = exp(-q s2).

    ``co`` the :class:`_Coefficients`, ``fm`` the :class:`_Forms` (``q`` the scaled form,
    ``s2`` the scale, possibly inf); only frequencies with ``q <= lcut`` are visited. The
    half plane is ``ky > 0`` (every kx) and ``ky = 0, kx > 0``; each stands for itself
    and its mirror.
    """
    re, im, dc = co.re, co.im, co.dc
    u, v, m11, m12, m22, s2, lcut = fm.u, fm.v, fm.m11, fm.m12, fm.m22, fm.s2, fm.lcut
    ny, nx, C = re.shape
    h2 = ny // 2
    w2 = nx // 2
    ox = 2.0 * math.pi / co.width
    oy = 2.0 * math.pi / co.height
    for n in range(u.shape[0]):
        for c in range(C):
            out[n, c] = dc[c]
        a, b, d, L, sc = m11[n], m12[n], m22[n], lcut[n], s2[n]
        sr, si = math.cos(ox * u[n]), math.sin(ox * u[n])
        for ky in range(0, h2 + 1):
            # kx range: a kx^2 + 2 b ky kx + (d ky^2 - L) <= 0
            if a > 0.0:
                disc = (b * ky) ** 2 - a * (d * ky * ky - L)
                if not disc >= 0.0:
                    continue
                r = math.sqrt(disc)
                flo = max((-b * ky - r) / a, -w2 - 1.0)  # clipped before the int conversion
                fhi = min((-b * ky + r) / a, w2 + 1.0)
                lo = max(int(math.ceil(flo)), -w2)
                hi = min(int(math.floor(fhi)), w2)
            else:
                if d * ky * ky > L:
                    continue
                lo, hi = -w2, w2
            if ky == 0:
                lo = max(lo, 1)  # DC added above; kx < 0 are the mirrors of kx > 0
            if lo > hi:
                continue
            # Each row starts from an exact cos/sin, then steps by e^{i ox u}.
            ph0 = ox * lo * u[n] + oy * ky * v[n]
            cr, ci = math.cos(ph0), math.sin(ph0)
            iy = ky + h2
            for kx in range(lo, hi + 1):
                qs = a * kx * kx + 2.0 * b * kx * ky + d * ky * ky
                wgt = 2.0 * math.exp(-qs * sc) if qs > 0.0 else 2.0
                if wgt > 0.0:
                    ix = kx + w2
                    for c in range(C):
                        out[n, c] += wgt * (re[iy, ix, c] * cr - im[iy, ix, c] * ci)
                t = cr * sr - ci * si
                ci = cr * si + ci * sr
                cr = t


@njit(cache=True, nogil=True)
def _lattice_kernel(lat, el, out):
    """out[n] = sum g(x) T_p(x) / sum g(x) over lattice points within the Mahalanobis radius.

    ``lat`` the :class:`_Lattice`, ``el`` the :class:`_Ellipses` (``g = exp(-d^T A d / 2)``).
    """
    grid, gw, gh = lat.grid, lat.gw, lat.gh
    uu, vv, ia, ib, ic, rad, ok = el.uu, el.vv, el.ia, el.ib, el.ic, el.rad, el.ok
    C = grid.shape[1]
    acc = np.zeros(C)
    for n in range(uu.shape[0]):
        if not ok[n]:
            continue
        a, b, c2, w = ia[n], ib[n], ic[n], rad[n]
        det = a * c2 - b * b
        # y-extent of the ellipse d^T A d <= w^2: |dy| <= w sqrt(a / det)
        ry = w * math.sqrt(a / det)
        y0 = int(math.ceil(vv[n] - ry))
        y1 = int(math.floor(vv[n] + ry))
        for k in range(C):
            acc[k] = 0.0
        wsum = 0.0
        w2 = w * w
        for my in range(y0, y1 + 1):
            dy = my - vv[n]
            disc = a * w2 - det * dy * dy
            if disc < 0.0:
                continue
            r = math.sqrt(disc)
            x0 = int(math.ceil(uu[n] + (-b * dy - r) / a))
            x1 = int(math.floor(uu[n] + (-b * dy + r) / a))
            iy = my % gh
            row = iy * gw
            for mx in range(x0, x1 + 1):
                dx = mx - uu[n]
                q = a * dx * dx + 2.0 * b * dx * dy + c2 * dy * dy
                g = math.exp(-0.5 * q)
                wsum += g
                base = row + mx % gw
                for k in range(C):
                    acc[k] += g * grid[base, k]
        for k in range(C):
            out[n, k] = acc[k] / wsum


# --------------------------------------------------------------------------- entry point


def sample_bandlimited(texture, s, t, J, *, sigma: float = 0.5, precision: str = "float64",
                       tolerance: float = DEFAULT_TOLERANCE, max_grid: int = MAX_GRID,
                       method: str = "auto", stats: dict | None = None) -> np.ndarray:
    """Band-limited truth per pixel (module docstring), float64 whatever ``precision``.

    Parameters
    ----------
    texture : fourtex.sampling.texture.Texture
    s, t : array_like (N,)
        Normalised coordinates (any real value; wrapped in float64 first).
    J : array_like (N, 2, 2)
        Footprint Jacobians, level-0 texels per pixel.
    sigma : float
        Gaussian pixel filter, pixels.
    precision : str
        Accepted for the common filter signature; the truth always computes in float64.
    tolerance : float
        Bound on every pixel's error, absolute (linear light), per channel.
    max_grid : int
        Largest upsampled lattice (texels) the lattice route may build.
    method : {"auto", "spectral", "lattice"}
        ``auto`` picks the cheaper route per pixel; ``spectral`` forces the direct sum;
        ``lattice`` uses the lattice wherever its bound holds (spectral elsewhere).
    stats : dict, optional
        Filled with ``pixels``, ``spectral`` / ``lattice`` (pixels per route),
        ``terms`` (spectral terms plus lattice reads, estimated), ``unconverged`` (0:
        the bound always holds), ``error`` ((N,) per-pixel bound, max over channels),
        ``max_error_estimate``.

    Returns
    -------
    ndarray (N, C) float64; rows with non-finite s, t or J are 0.
    """
    sigma = check_sigma(sigma)
    s, t, J = check_coords(s, t, J)
    if not (np.isfinite(tolerance) and tolerance > 0):
        raise ValueError(f"tolerance must be a positive number, got {tolerance!r}")
    if method not in ("auto", "spectral", "lattice"):
        raise ValueError(f"method must be 'auto', 'spectral' or 'lattice', got {method!r}")
    if int(max_grid) != max_grid or max_grid < 1:
        raise ValueError(f"max_grid must be a positive integer, got {max_grid!r}")
    return bandlimited_pass(texture, s, t, J, sigma=sigma, tolerance=float(tolerance), max_grid=int(max_grid),
                            method=method, stats=stats)


class _Pixels(NamedTuple):
    """What both routes need per pixel (:func:`_pixel_geometry`), all (N,) unless noted.

    Attributes
    ----------
    ok : bool, rows with finite s, t and J.
    u, v : level-0 texel coordinates of the centre, wrapped into [0, W) x [0, H).
    e2 : the power of two J was scaled by (``J = Js 2^e2``).
    det : determinant of the scaled J.
    jj : (N, 2, 2) ``Js Js^T``.
    l2 : minor axis (texels per pixel); abs_det : ``|det J|``; s2 : ``2^(2 e2) sigma^2 / 2``.
    """

    ok: np.ndarray
    u: np.ndarray
    v: np.ndarray
    e2: np.ndarray
    det: np.ndarray
    jj: np.ndarray
    l2: np.ndarray
    abs_det: np.ndarray
    s2: np.ndarray


def _pixel_geometry(s, t, J, sigma, W, H) -> _Pixels:
    ok = np.isfinite(s) & np.isfinite(t) & np.isfinite(J).all(axis=(1, 2))
    Jv = np.where(ok[:, None, None], J, 0.0)
    u = np.where(ok, np.mod(wrap_unit(np.where(ok, s, 0.0)) * W - 0.5, W), 0.0)
    v = np.where(ok, np.mod(wrap_unit(np.where(ok, t, 0.0)) * H - 0.5, H), 0.0)
    # Exact power-of-two scaling keeps J J^T finite for entries up to 1e308.
    jmax = np.abs(Jv).max(axis=(1, 2))
    e2 = np.where(jmax > 0, np.ceil(np.log2(np.maximum(jmax, 1e-300))), 0.0)
    e2 = np.clip(e2, -1000, 1000)
    Js = Jv * np.exp2(-e2)[:, None, None]
    with np.errstate(over="ignore"):
        s2 = np.exp2(2 * e2) * (0.5 * sigma * sigma)  # may be inf for huge J: exp(-q inf) = 0
    det = Js[:, 0, 0] * Js[:, 1, 1] - Js[:, 0, 1] * Js[:, 1, 0]  # of the scaled J
    # Singular values of the scaled J (closed form), l2 = |det| / l1.
    fro = (Js ** 2).sum(axis=(1, 2))
    l1s = np.sqrt(0.5 * (fro + np.sqrt(np.maximum(fro * fro - 4 * det * det, 0.0))))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        l2 = np.where(l1s > 0, np.abs(det) / l1s, 0.0) * np.exp2(e2)
        abs_det = np.abs(det) * np.exp2(2 * e2)
    jj = np.einsum("nik,njk->nij", Js, Js)
    return _Pixels(ok, u, v, e2, det, jj, l2, abs_det, s2)


def _lattice_routes(px: _Pixels, sigma, W, H, A, tolerance, max_grid, method, cost_a):
    """Per pixel the smallest lattice factor whose bound holds and that beats the spectral
    cost ``cost_a`` (or any, for ``method="lattice"``): ``(route_p, rad, err, cost_b)``,
    ``route_p`` 0 for the spectral route."""
    N = px.ok.shape[0]
    route_p = np.zeros(N, dtype=np.int64)  # 0 = spectral
    rad = np.zeros(N)
    err = np.zeros(N)
    cost_b = np.full(N, np.inf)
    sl2 = sigma * px.l2
    target = tolerance / A if A > 0 else 1.0
    if method == "spectral" or not A > tolerance:
        return route_p, rad, err, cost_b
    for p in LATTICE_FACTORS:
        if p * p * W * H > max_grid:
            break
        # sigma l2 p < 0.3 cannot meet any tolerance (the aliasing sum alone exceeds 1e-2).
        todo = px.ok & (route_p == 0) & np.isfinite(sl2) & (sl2 * p >= 0.3)
        if not todo.any():
            break
        w_p = np.full(N, 40.0)
        w_p[todo] = _lattice_radius(sl2[todo], p, target)
        e = np.full(N, np.inf)
        e[todo] = lattice_bound(sl2[todo], p, w_p[todo])
        fine = todo & (e * A <= tolerance)
        with np.errstate(over="ignore", invalid="ignore"):
            c_p = np.pi * w_p ** 2 * sigma * sigma * px.abs_det * p * p + 2 * w_p * p * sigma * np.sqrt(
                np.maximum(px.jj[:, 1, 1], 0)) * np.exp2(px.e2)
        take = fine & ((method == "lattice") | (c_p < cost_a))
        route_p[take] = p
        rad[take] = w_p[take]
        err[take] = e[take] * A
        cost_b[take] = c_p[take]
    return route_p, rad, err, cost_b


def _lattice_values(texture, sp: _Spectrum, px: _Pixels, sigma, p, sel, rad) -> np.ndarray:
    """The lattice route with factor ``p`` for the pixels ``sel``: (len(sel), C)."""
    grid = np.asarray(texture.pixels, dtype=np.float64) if p == 1 else sp.grid(p)
    gh, gw = grid.shape[:2]
    lat = _Lattice(np.ascontiguousarray(grid.reshape(-1, sp.c)), gw, gh)
    # Inverse covariance of the texture-space Gaussian in fine-lattice units:
    # (sigma^2 J J^T)^-1 / p^2 = adj(J J^T) / (sigma^2 det(J)^2 p^2), from the scaled J.
    k = 1.0 / (sigma * sigma * px.det[sel] ** 2 * p * p) * np.exp2(-2 * px.e2[sel])
    el = _Ellipses(px.u[sel] * p, px.v[sel] * p, px.jj[sel, 1, 1] * k, -px.jj[sel, 0, 1] * k,
                   px.jj[sel, 0, 0] * k, rad[sel], np.ones(sel.size, dtype=np.bool_))
    res = np.zeros((sel.size, sp.c))

    def run(a, b):
        _lattice_kernel(lat, _Ellipses(*(x[a:b] for x in el)), res[a:b])

    for_row_blocks(run, sel.size)
    return res


def bandlimited_pass(texture, s, t, J, *, sigma: float, tolerance: float, max_grid: int = MAX_GRID,
                     method: str = "auto", stats: dict | None = None) -> np.ndarray:
    """:func:`sample_bandlimited` on validated inputs (float64 ``s, t`` (N,), ``J`` (N, 2, 2))."""
    sp = _spectrum_of(texture)
    H, W, C = sp.h, sp.w, sp.c
    N = s.shape[0]
    px = _pixel_geometry(s, t, J, sigma, W, H)
    ok = px.ok
    A = float(sp.abs_sum.max(initial=0.0))
    out = np.zeros((N, C))
    # --- spectral route: the ellipse q <= L, in frequency-index units
    L = math.log(A / tolerance) if A > tolerance else 0.0
    fx, fy = 2 * np.pi / W, 2 * np.pi / H
    # |J^T omega|^2 = omega^T (J J^T) omega, omega = (fx kx, fy ky)
    m11 = px.jj[:, 0, 0] * fx * fx
    m12 = px.jj[:, 0, 1] * fx * fy
    m22 = px.jj[:, 1, 1] * fy * fy
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        lcut = L / px.s2  # inf for tiny J (every frequency), 0 for huge J
        half = 0.5 * (2 * (W // 2) + 1) * (2 * (H // 2) + 1)
        area = L * W * H / (2 * np.pi * sigma * sigma * px.abs_det) / 2 if L > 0 else np.ones(N)
        cost_a = TERM_COST * np.minimum(np.where(np.isfinite(area), area, half), half) + 4
    route_p, rad, err, cost_b = _lattice_routes(px, sigma, W, H, A, tolerance, max_grid, method, cost_a)
    spec = ok & (route_p == 0)
    err[spec] = math.exp(-L) * A if A > tolerance else A
    if spec.any():
        idx = np.flatnonzero(spec)
        res = np.zeros((idx.size, C))
        if A <= tolerance:  # every term but DC together is below the tolerance
            res[:] = sp.dc
        else:
            co = _Coefficients(sp.re, sp.im, sp.dc, W, H)
            fm = _Forms(px.u[idx], px.v[idx], m11[idx], m12[idx], m22[idx], px.s2[idx], lcut[idx])

            def run(a, b):
                _spectral_kernel(co, _Forms(*(x[a:b] for x in fm)), res[a:b])

            for_row_blocks(run, idx.size)
        out[idx] = res
    for p in LATTICE_FACTORS:
        sel = np.flatnonzero(route_p == p)
        if sel.size:
            out[sel] = _lattice_values(texture, sp, px, sigma, p, sel, rad)
    if stats is not None:
        terms = np.where(route_p > 0, cost_b, (cost_a - 4) / TERM_COST)
        stats.update(pixels=int(ok.sum()), spectral=int(spec.sum()), lattice=int((route_p > 0).sum()),
                     terms=int(np.sum(np.where(ok, terms, 0.0))), unconverged=0,
                     error=np.where(ok, err, 0.0), max_error_estimate=float(err[ok].max(initial=0.0)),
                     capped=0)
    return out
