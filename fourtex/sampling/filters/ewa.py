"""Gaussian elliptical weighted average (EWA) on the box pyramid (docs/design.md §7).

The pixel filter ``g(X) = exp(-|X|^2 / (2 sigma^2))`` mapped through the footprint
``u = u0 + J X`` is a Gaussian in texture space with covariance
``Sigma = sigma^2 J J^T`` (level-0 texels^2), standard deviations ``sigma*l1`` and
``sigma*l2`` along ``e1, e2`` (Greene & Heckbert 1986, Heckbert 1989). The filtered
value is the Sigma-weighted average of the texture's bilinear reconstruction — what
the brute-force ``reference`` computes — and EWA evaluates it cheaply on a MIP level.

How this implementation evaluates it
------------------------------------
* **Anisotropy clamp**: ``l2 >= l1 / max_anisotropy`` (default 16): blur, not alias.
* **Level from the minor axis**: ``lod = clamp(log2(sigma * l2 / level_texels), 0,
  Lmax)`` (``level_texels`` default 0.75). On level ``floor(lod)`` the minor axis
  has a standard deviation of 0.75-1.5 texels, so the tap count is bounded by about
  ``(2 R)^2 * 1.5^2 * max_anisotropy`` whatever the footprint size — also for
  footprints larger than the whole texture (the 1x1 level is read directly). Levels
  ``floor(lod)`` and ``floor(lod) + 1`` are blended by ``frac(lod)``.
* **Variance matching (reconstruction term)**: the taps are *bilinear* lookups of
  the level, so each contributes the level's tent (variance ``a^2/6`` per axis in
  level-0 texels, ``a = W / W_L``), on top of the pyramid's own blur ``V_L``
  (:func:`fourtex.preprocess.boxpyramid.level_variances`; ``(a^2 - 1)/12`` for power-of-two
  sides). The target kernel is the level-0 tent (1/6) convolved with Sigma, so the
  tap Gaussian on level L uses ``Sigma_L = Sigma + (1 - a^2)/6 - V_L`` per axis
  (``= Sigma - (a^2 - 1)/4`` for power-of-two sides; eigenvalues clamped at 0):
  every level aims at the same value. On level 0 it is Sigma itself, so a footprint
  much smaller than a texel returns the plain bilinear lookup, and every footprint
  covers at least the 2x2 texels of one bilinear tap.
* **Quadrature of the tap Gaussian** along each eigen-axis of Sigma_L (standard
  deviation ``d`` in texels of level L), centred on the pixel's exact position:
  ``d < 0.02``: one tap; ``d < 0.3``: 3-point Gauss-Hermite (``0, +-sqrt(3) d``,
  weights 2/3, 1/6, 1/6); otherwise taps ``h`` apart out to ``radius * d``
  (default ``radius`` 3) with ``h = min(1, d)`` (the rule's error on a component of
  ``f`` cycles/texel is about ``exp(-2 pi^2 (d/h - d f)^2)``, and ``h <= 1`` texel
  keeps the level's content from aliasing). Coarser spacing (1.5 d) measurably
  raised the error for small footprints. Both axes uniform: the taps fill the ellipse
  ``|(x1/d1, x2/d2)| <= radius``. When the major axis is long (``d1 >= 1.5 h``
  with ``h = 1/max(|e1x|, |e1y|)``), taps along it are spaced so that the texture
  axis closest to ``e1`` advances exactly one texel per tap: that bilinear fraction
  is constant along a row and the other coordinate is updated incrementally, which
  makes the long rows of anisotropic footprints cheap.
* Levels with one side of 1 texel are constant along that side: the taps run along
  the other axis only, with the marginal variance.

Consequence used by the tests: for an isotropic footprint ``J = l I`` whose LOD is
an integer L and whose tap Gaussian has ``s_L >= 1`` texel (so the taps sit on the
texel lattice), EWA equals ``gaussian_filter(level_L, s_L, mode="wrap")``
bilinearly interpolated at (s, t), with ``s_L^2 = ((sigma l)^2 + (1 - a^2)/6 - V_L)
/ a^2`` texels of level L (up to the truncation at ``radius``). With the default
``level_texels`` the integer-LOD case has ``s_L < 1``; the taps then sample the
continuous Gaussian more finely than the lattice, which is the better answer.

Odd-sized textures: maketx's pyramid resamples odd levels bilinearly (see
:mod:`fourtex.preprocess.boxpyramid`), which aliases; EWA inherits that (about 3x the error
of a power-of-two texture in the test-suite's white-noise check).

The kernel is numba-compiled; ``precision="float32"`` runs the tap loop in float32
(tap positions are small offsets from an integer texel, so float32 keeps the
sub-texel accuracy on large levels); per-pixel set-up is float64.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from fourtex._kernels.bilinear import split_weights, tap4, wrap_index
from fourtex._kernels.fastmath import exp_neg
from fourtex._kernels.linalg import svd2, sym_eig
from fourtex._kernels.simd import lane, load4, splat4, zeros4
from fourtex._kernels.threads import for_row_blocks
from fourtex.preprocess.boxpyramid import level_variances
from fourtex.sampling.filters.common import check_precision, packed_levels
from fourtex.sampling.filters.contract import Contract, Filter, FilterOptions, option
from fourtex.sampling.filters.registry import FILTERS
from fourtex.sampling.footprint import MIN_AXIS

__all__ = ["EWA", "EwaOptions", "AnisotropyOptions", "MAX_RADIUS", "MAX_LEVEL_TEXELS"]

# Gauss-Hermite / uniform switch points in texels of standard deviation (module doc).
_ONE_TAP_SD = 0.02
_GH3_SD = 0.3
# Uniform rule: spacing h = min(1, sd) texels. Its error on a component of f cycles
# per texel is about exp(-2 pi^2 (sd/h - sd f)^2): 6e-5 at sd f = 0.3 for h = sd,
# where the Gaussian itself has attenuated that component to 0.17.
# Long rows (one primary texel per tap, spacing h_dda <= sqrt(2)) are used once
# h_dda <= sd / _DDA_FACTOR.
_DDA_FACTOR = 1.5
# Longest tap Gaussian, in multiples of the level's larger side (bounds memory/time).
_MAX_PERIODS = 16.0
#: Largest truncation radius, standard deviations: the Gaussian's weight beyond 9 is below
#: exp(-40.5) = 2.6e-18 of the centre's, under float64's resolution, so a larger radius
#: only adds taps (the rule buffers grow with it: radius 1e6 asked for terabytes).
MAX_RADIUS = 9.0
#: Largest ``level_texels``: the finer level is entered once the minor axis is this many of
#: its texels, so the taps grow with its square (8: about 100x the default's).
MAX_LEVEL_TEXELS = 8.0


class _EwaSettings(NamedTuple):
    """The scalar settings of one :func:`sample_ewa` call, as the kernel reads them.

    Attributes
    ----------
    width, height : float
        Level-0 size, texels.
    sigma : float
        Pixel-filter standard deviation, pixels.
    max_aniso : float
        Anisotropy clamp (``l2 >= l1 / max_aniso``); <= 0 means none.
    level_texels : float
        Minor-axis standard deviation, texels of the finer level, that enters a level.
    radius : float
        Truncation radius of the Gaussian, standard deviations.
    """

    width: float
    height: float
    sigma: float
    max_aniso: float
    level_texels: float
    radius: float


class _Level(NamedTuple):
    """One level of the packed pyramid ``data`` (P, 4): rows ``off : off + w * h``, row-major.

    Scalars only, like :class:`_Rule` and :class:`_Start`: the tap loops get the arrays
    (``data``; ``cv``, float64 -> data dtype casts; ``acc``, the level's float64 channel
    totals; the rules' nodes and weights) as arguments of their own, because a NamedTuple
    holding arrays costs reference counting each time the loops build or read it (EWA
    ran about 1.2x slower that way).

    Attributes
    ----------
    off : int
        First row of the level.
    w, h : int
        Level size, texels.
    """

    off: int
    w: int
    h: int


class _Rule(NamedTuple):
    """A quadrature rule along one axis of the tap Gaussian (see :func:`_axis_rule`); its
    offsets (texels of the level; unused by long rows) and weights travel beside it as
    arrays ``nodes, weights`` (>= n_taps,).

    Attributes
    ----------
    n_taps : int
        Taps (long rows: the taps on one side of the centre).
    kind : int
        0 single tap, 1 Gauss-Hermite, 2 uniform.
    sd : float
        Standard deviation along the axis, texels of the level.
    long_rows : bool
        Major axis only: taps one primary texel apart (the kernel's long-row loop, :class:`_Row`).
    spacing : float
        Major axis only: ``1 / max(|ex|, |ey|)``, the long rows' tap spacing, texels.
    """

    n_taps: int
    kind: int
    sd: float
    long_rows: bool
    spacing: float


class _Start(NamedTuple):
    """The pixel's centre on one level.

    Attributes
    ----------
    x, y : float
        Continuous texel coordinates of the level (texel centres at integers).
    ix, iy : int
        ``floor(x), floor(y)`` wrapped into the level.
    fx, fy : float
        ``x - floor(x)``, ``y - floor(y)``, in [0, 1).
    """

    x: float
    y: float
    ix: int
    iy: int
    fx: float
    fy: float


class _Row(NamedTuple):
    """A long row's first tap (:func:`_row_start`): offsets in elements of the (P, 4)
    ``data`` (4 per texel), so a load needs no multiplication.

    Attributes
    ----------
    tp, tq : float
        Bilinear fractions along the primary and secondary axes (tp is the row's).
    dq : float
        Secondary step per tap, |dq| <= 1.
    a0, Sp, alast : int
        Primary column offset, its stride and the last column's offset (then 0).
    q0, Sq, qfirst, qlast : int
        Secondary line offset, its stride, the first and the last line's offsets.
    """

    tp: float
    tq: float
    dq: float
    a0: int
    Sp: int
    alast: int
    q0: int
    Sq: int
    qfirst: int
    qlast: int


@njit(cache=True)
def _axis_rule(sd, radius, h, nodes, wts):
    """Quadrature of a 1-D Gaussian of std ``sd``: fills nodes/wts, returns (count, kind).

    kind 0: single tap, 1: 3-point Gauss-Hermite, 2: uniform spacing ``h`` (offsets
    ``i h`` with ``|i h| <= radius sd``). Buffers must hold ``2 radius sd / h + 1``.
    """
    if sd < _ONE_TAP_SD:
        nodes[0] = 0.0
        wts[0] = 1.0
        return 1, 0
    if sd < _GH3_SD:
        r3 = math.sqrt(3.0) * sd
        nodes[0] = -r3
        nodes[1] = 0.0
        nodes[2] = r3
        wts[0] = 1.0 / 6.0
        wts[1] = 2.0 / 3.0
        wts[2] = 1.0 / 6.0
        return 3, 1
    m = int(math.floor(radius * sd / h))
    if m < 0:  # sd NaN or inf: int() gave INT64_MIN; one tap, as the full loop gives then
        nodes[0] = m * h
        wts[0] = math.exp(-0.5 * (nodes[0] / sd) ** 2)
        return 1, 2
    for i in range(m + 1):
        x = i * h
        nodes[m - i] = -x
        nodes[m + i] = x  # after -x: the centre node is +0.0
    _half_gaussian(wts, m, h, sd)
    return 2 * m + 1, 2


@njit(cache=True, error_model="numpy")
def _half_gaussian(w, m, h, sd):
    """``w[m + i] = w[m - i] = exp(-(i h / sd)**2 / 2)`` for ``i = 0 .. m`` (``m >= 0``).

    One exp per symmetric pair ((-x / sd)**2 == (x / sd)**2 exactly), from the
    branch-free :func:`fourtex._kernels.fastmath.exp_neg`, so the loop vectorises
    (``error_model="numpy"``: no zero-division guard); within 1 ulp of ``math.exp``.
    """
    for i in range(m + 1):
        w[m + i] = exp_neg(-0.5 * (i * h / sd) ** 2)
    for i in range(1, m + 1):
        w[m - i] = w[m + i]


@njit(cache=True, inline="always")
def _room(radius, sd):
    """Rule buffer length that holds the taps of a Gaussian of std ``sd``."""
    return int(2.0 * radius * max(sd, 1.0)) + 3


@njit(cache=True, inline="always")
def _finite_pixel(s, t, J, n):
    return (np.isfinite(J[n, 0, 0]) and np.isfinite(J[n, 0, 1]) and np.isfinite(J[n, 1, 0])
            and np.isfinite(J[n, 1, 1]) and np.isfinite(s[n]) and np.isfinite(t[n]))


@njit(cache=True, inline="always")
def _texture_gaussian(J, n, opt):
    """Covariance ``Sigma = sigma^2 J J^T`` (level-0 texels^2) after the anisotropy clamp,
    and its minor-axis standard deviation: ``(sxx, sxy, syy, sigma * l2)``."""
    l1, l2, e1x, e1y, _vx, _vy, _sg = svd2(J[n, 0, 0], J[n, 0, 1], J[n, 1, 0], J[n, 1, 1])
    l1 = max(l1, MIN_AXIS)
    l2 = max(l2, MIN_AXIS)
    if opt.max_aniso > 0.0:
        l2 = max(l2, l1 / opt.max_aniso)
    q1 = (opt.sigma * l1) ** 2
    q2 = (opt.sigma * l2) ** 2
    return (q1 * e1x * e1x + q2 * e1y * e1y, (q1 - q2) * e1x * e1y, q1 * e1y * e1y + q2 * e1x * e1x,
            opt.sigma * l2)


@njit(cache=True, inline="always")
def _level_pair(minor_sd, level_texels, nl):
    """The finer level ``L0`` and the blend ``f`` towards ``L0 + 1`` (0 on the last level)."""
    lod = min(max(math.log2(minor_sd / level_texels), 0.0), nl - 1.0)
    L0 = int(math.floor(lod))
    f = lod - L0
    if L0 >= nl - 1:
        L0 = nl - 1
        f = 0.0
    return L0, f


@njit(cache=True, inline="always")
def _level_axes(pyr_var, opt, cov, L, wL, hL):
    """Standard deviations ``d1 >= d2`` (texels of level L) and major axis ``(ex, ey)`` of
    the tap Gaussian on level L (variance matching, module docstring)."""
    sxx, sxy, syy = cov
    a = opt.width / wL
    b = opt.height / hL
    # Covariance on this level's lattice, less what the pyramid and the
    # bilinear tent of this level already contribute (variance matching):
    # target tent(1/6) + Sigma = pyr_var + tent(a^2/6) + Sigma_L.
    pxx = (sxx + (1.0 - a * a) / 6.0 - pyr_var[L, 0]) / (a * a)
    pyy = (syy + (1.0 - b * b) / 6.0 - pyr_var[L, 1]) / (b * b)
    pxy = sxy / (a * b)
    if hL == 1:  # level constant along y: marginal along x
        lam1, lam2, ex, ey = max(pxx, 0.0), 0.0, 1.0, 0.0
    elif wL == 1:
        lam1, lam2, ex, ey = max(pyy, 0.0), 0.0, 0.0, 1.0
    else:
        lam1, lam2, ex, ey = sym_eig(pxx, pxy, pyy)
        lam1 = max(lam1, 0.0)
        lam2 = max(lam2, 0.0)
    # A Gaussian this many level-sizes long already averages the (periodic)
    # level out; the cap bounds the taps when max_anisotropy is None.
    cap = _MAX_PERIODS * max(wL, hL)
    d1 = min(math.sqrt(lam1), cap)
    return d1, min(math.sqrt(lam2), d1), ex, ey


@njit(cache=True, inline="always")
def _major_rule(n1, w1, d1, ex, ey, radius):
    """The `_Rule` along the major axis, into ``n1, w1``: long rows with one primary
    texel per tap when the axis is long enough (``w1[m1 + i] = w1[m1 - i]``, the weight
    of tap ``i``, ``|i| <= m1``, so a row reads its weights in order), else a general rule."""
    hd = 1.0 / max(abs(ex), abs(ey))
    if _DDA_FACTOR * hd <= d1:
        m1 = int(math.floor(radius * d1 / hd))
        _half_gaussian(w1, m1, hd, d1)
        return _Rule(m1, 2, d1, True, hd)
    m1, kind1 = _axis_rule(d1, radius, min(1.0, d1), n1, w1)
    return _Rule(m1, kind1, d1, False, hd)


@njit(cache=True, inline="always")
def _level_start(sw, tw, wL, hL):
    x = sw * wL - 0.5  # continuous texel coordinates on this level
    y = tw * hL - 0.5
    xf = math.floor(x)
    yf = math.floor(y)
    return _Start(x, y, wrap_index(int(xf), wL), wrap_index(int(yf), hL), x - xf, y - yf)


# long: the compiled per-lookup loop over two levels; numba inlines no closures and a split would
# pass the footprint's dozen locals through each call (docs/performance.md).
@njit(cache=True, nogil=True)
def _ewa_kernel(pyr, pyr_var, opt, s, t, J, out):
    """out[n] = sum over two levels of w_L * EWA_L(n) (module docstring); 0 if invalid.

    pyr a PackedLevels (data (P, 4) float32/64, channels zero-padded to 4 lanes); pyr_var (n_levels, 2) the pyramid's
    blur per level (boxpyramid.level_variances); opt an `_EwaSettings`; s, t (N,), J (N, 2, 2)
    float64; out (N, C). The arrays leave their NamedTuples once, and the tap loops of
    both kinds of row stay in this loop: a step with array arguments costs reference
    counting per call (atomic, per row). That is why the kernel is long (126 lines):
    splitting the row loops out made EWA 1.19-1.25x slower; docs/choices.md,
    "Kernel arguments: NamedTuples at the entry, plain arrays in the steps (issue 8)".
    """
    data, offs, ws, hs = pyr.data, pyr.offsets, pyr.widths, pyr.heights
    nl = ws.shape[0]
    C = out.shape[1]
    cv = np.empty(8, dtype=data.dtype)  # float64 -> data dtype casts
    cv[0] = 1.0
    one = cv[0]
    zero = one - one
    ones = splat4(one)
    acc = np.zeros(4)  # float64 totals of per-row sums (rows sum in the data dtype)
    n1, w1 = np.empty(256), np.empty(256, dtype=data.dtype)  # major-axis rule
    n2, w2 = np.empty(256), np.empty(256)  # minor-axis rule
    r2 = opt.radius * opt.radius
    for n in range(s.shape[0]):
        for c in range(C):
            out[n, c] = 0
        if not _finite_pixel(s, t, J, n):
            continue
        sxx, sxy, syy, minor_sd = _texture_gaussian(J, n, opt)
        L0, f = _level_pair(minor_sd, opt.level_texels, nl)
        # np.floor stays float64: numba's math.floor returns int64, which overflows for |s| >= 2^63.
        sw = s[n] - np.floor(s[n])
        tw = t[n] - np.floor(t[n])
        for k in range(2):
            L = L0 + k
            wl = (1.0 - f) if k == 0 else f
            if wl <= 0.0:
                continue
            lv = _Level(offs[L], ws[L], hs[L])
            if lv.w == 1 and lv.h == 1:
                cv[0] = wl
                for c in range(C):
                    out[n, c] += cv[0] * data[lv.off, c]
                continue
            d1, d2, ex, ey = _level_axes(pyr_var, opt, (sxx, sxy, syy), L, lv.w, lv.h)
            need1, need2 = _room(opt.radius, d1), _room(opt.radius, d2)
            if need1 > n1.shape[0]:
                n1, w1 = np.empty(2 * need1), np.empty(2 * need1, dtype=w1.dtype)
            if need2 > n2.shape[0]:
                n2, w2 = np.empty(2 * need2), np.empty(2 * need2)
            # Rows: quadrature along the minor axis e2 = (-ey, ex), each along e1.
            m2, kind2 = _axis_rule(d2, opt.radius, min(1.0, d2), n2, w2)
            major = _major_rule(n1, w1, d1, ex, ey, opt.radius)
            st = _level_start(sw, tw, lv.w, lv.h)
            for c in range(4):
                acc[c] = 0
            wsum = 0.0
            for j in range(m2):
                o2 = n2[j]
                # Ellipse truncation only where both axes use the uniform rule.
                lim = r2 - (o2 / d2) ** 2 if kind2 == 2 and major.kind == 2 else r2
                if major.long_rows:
                    nj = min(int(math.floor(d1 * math.sqrt(max(lim, 0.0)) / major.spacing)), major.n_taps)
                    # The taps of a long row: weights w2[j] * w1[kt], kt = n_taps - nj ..
                    # n_taps + nj; the column advances one texel per tap, the secondary
                    # coordinate by dq. In this loop, not a step of its own: a call with
                    # array arguments costs atomic reference counts per row.
                    rw = _row_start(lv, ex, ey, st.x + o2 * -ey, st.y + o2 * ex, nj)
                    cv[0] = rw.tp
                    cv[1] = rw.tq
                    cv[2] = rw.dq
                    cv[3] = w2[j]
                    # The bilinear weights are computed in all four lanes too (the same
                    # operations in each), so no weight needs a broadcast per texel.
                    tp, tq, dq, g2 = splat4(cv[0]), splat4(cv[1]), splat4(cv[2]), splat4(cv[3])
                    a0, Sp, alast = rw.a0, rw.Sp, rw.alast
                    q0, Sq, qfirst, qlast = rw.q0, rw.Sq, rw.qfirst, rw.qlast
                    q1 = q0 + Sq if q0 != qlast else qfirst  # the next line, carried
                    rsum = 0.0
                    sv = zeros4(one)  # the channel sums in one SIMD register
                    for kt in range(np.uint64(major.n_taps - nj), np.uint64(major.n_taps + nj + 1)):
                        wt = g2 * splat4(w1[kt])
                        w00, w01, w10, w11 = split_weights(wt, tp, tq)
                        a1 = a0 + Sp if a0 != alast else 0
                        sv += (w00 * load4(data, q0 + a0) + w01 * load4(data, q0 + a1)
                               + w10 * load4(data, q1 + a0) + w11 * load4(data, q1 + a1))
                        rsum += lane(wt, 0)
                        # next column; the secondary fraction moves by dq and may cross a line
                        a0 = a1
                        tq += dq
                        if lane(tq, 0) >= one:
                            tq -= ones
                            q0 = q1
                            q1 = q1 + Sq if q1 != qlast else qfirst
                        elif lane(tq, 0) < zero:
                            tq += ones
                            q1 = q0
                            q0 = q0 - Sq if q0 != qfirst else qlast
                    for c in range(4):
                        acc[c] += lane(sv, c)
                    wsum += rsum
                else:
                    cv[0] = st.fx - o2 * ey
                    cv[1] = st.fy + o2 * ex
                    cv[2] = ex
                    cv[3] = ey
                    cv[4] = w2[j]
                    rx, ry, cex, cey, g2c = cv[0], cv[1], cv[2], cv[3], cv[4]
                    # Taps inside the ellipse: |n1[i]| grows monotonically away from the
                    # centre, so they form one run i0 .. i1 - 1 (no branch per tap).
                    i0, i1 = 0, major.n_taps
                    if major.kind == 2:
                        while i0 < i1 and (n1[i0] / major.sd) ** 2 > lim + 1e-9:
                            i0 += 1
                        while i1 > i0 and (n1[i1 - 1] / major.sd) ** 2 > lim + 1e-9:
                            i1 -= 1
                    sv = zeros4(g2c)
                    for i in range(i0, i1):
                        cv[0] = n1[i]
                        o1c = cv[0]
                        wt = g2c * w1[i]
                        sv += tap4(data, lv.off, lv.w, lv.h, st.ix, st.iy, rx + o1c * cex, ry + o1c * cey, wt)
                        wsum += wt
                    for c in range(4):
                        acc[c] += lane(sv, c)
            cv[0] = wl / wsum
            for c in range(C):
                out[n, c] += cv[0] * acc[c]


@njit(cache=True, inline="always")
def _dda_axes(ex, ey, cx, cy, nj, wL, hL):
    """Long-row set-up: the primary axis is the texture axis closest to ``(ex, ey)``.

    Returns ``(p0, q0, dq, Pp, Pq, Sp, Sq)``: the first tap's primary / secondary
    coordinates, the secondary step per tap, the level's extents along the two axes and
    their texel strides.
    """
    if abs(ex) >= abs(ey):
        if ex < 0.0:
            ex, ey = -ex, -ey
        dq = ey / ex  # secondary step per tap
        return cx - nj, cy - nj * dq, dq, wL, hL, 1, wL
    if ey < 0.0:
        ex, ey = -ex, -ey
    dq = ex / ey
    return cy - nj, cx - nj * dq, dq, hL, wL, wL, 1


@njit(cache=True, inline="always")
def _row_start(lv, ex, ey, cx, cy, nj):
    """The `_Row` of the long row with taps at (cx, cy) + i h (ex, ey), |i| <= nj, one
    primary texel apart (``h = 1/max(|ex|, |ey|)``); its taps run in the kernel."""
    p0, q0, dq, Pp, Pq, Sp, Sq = _dda_axes(ex, ey, cx, cy, nj, lv.w, lv.h)
    pf = math.floor(p0)
    qf = math.floor(q0)
    ip = wrap_index(int(pf), Pp)
    iq = wrap_index(int(qf), Pq)
    qfirst = 4 * lv.off
    return _Row(p0 - pf, q0 - qf, dq, 4 * ip * Sp, 4 * Sp, 4 * (Pp - 1) * Sp, qfirst + 4 * iq * Sq, 4 * Sq, qfirst,
                qfirst + 4 * (Pq - 1) * Sq)


@dataclass(frozen=True)
class AnisotropyOptions(FilterOptions):
    """The anisotropy clamp, shared by ``ewa`` and the GPU's ``gl-aniso``.

    Attributes
    ----------
    max_anisotropy : float >= 1 or None
        Minor axis widened to ``l1 / max_anisotropy``; None: no clamp (``ewa``: the tap
        count then grows with the anisotropy, bounded by a Gaussian 16 level-sizes long;
        ``gl-aniso``: the driver's limit).
    """

    max_anisotropy: float | None = option(16.0, "real", low=1.0, none=True)


@dataclass(frozen=True)
class EwaOptions(AnisotropyOptions):
    """Options of ``ewa`` (module docstring).

    Attributes
    ----------
    max_anisotropy : float >= 1 or None
        See :class:`AnisotropyOptions`.
    radius : float in (0, MAX_RADIUS]
        Truncation radius of the Gaussian in standard deviations.
    level_texels : float in (0, MAX_LEVEL_TEXELS]
        Minor-axis standard deviation, in texels of the finer level, at which that
        level is entered. Larger is slower and marginally more accurate (1.0 costs
        about 1.7x the time of 0.75 for ~1% lower error in the benchmark scenes).
    """

    radius: float = option(3.0, "real", low=0.0, low_open=True, high=MAX_RADIUS)
    level_texels: float = option(0.75, "real", low=0.0, low_open=True, high=MAX_LEVEL_TEXELS)


def _run(texture, s, t, J, opts: EwaOptions, *, sigma: float, precision: str) -> np.ndarray:
    """Gaussian EWA lookup on ``texture.box_levels()`` (module docstring).

    Returns (N, C) float64; rows with non-finite s, t or J are 0.
    """
    dtype = check_precision(precision)
    mx = 0.0 if opts.max_anisotropy is None else opts.max_anisotropy
    packed = packed_levels(texture, dtype, lanes=4)
    H0, W0 = texture.pixels.shape[:2]
    out = np.empty((s.shape[0], texture.channels), dtype=dtype)
    pyr_var = level_variances(W0, H0)
    J = np.ascontiguousarray(J)

    opt = _EwaSettings(float(W0), float(H0), sigma, mx, opts.level_texels, opts.radius)

    def run(a, b):
        _ewa_kernel(packed, pyr_var, opt, s[a:b], t[a:b], J[a:b], out[a:b])

    for_row_blocks(run, s.shape[0])
    return out.astype(np.float64)


EWA = FILTERS.register("ewa", Filter(
    "ewa", _run, EwaOptions, summary="Gaussian elliptical weighted average on the box pyramid",
    contract=Contract(convex=True, wide="top-level", centre="bilinear")))
