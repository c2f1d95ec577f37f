"""The ``fourier`` filter on spline bundles: B-spline probes plus residual terms (docs/spline.md §4).

``fourier`` calls :func:`sample_fourier_spline` when its data was made with
``scheme="spline"``. Per pixel, on the footprint of ``2 sigma J`` (docs/design.md §6):

1. **Geometry** (:func:`_pixel`): the closed-form SVD, the angle sector, the
   elongation class ``E`` and the base of :func:`fourtex.preprocess.spline.probe_config`
   -- levels ``L0``, ``L1``, blend ``f``, ``count`` probes at
   ``(i - (count - 1) / 2) spacing`` along the major axis with weights ``w_i``.
2. **Base** (:func:`_spline_tap`, per probe and level): ``sum_i w_i ((1 - f) B_L0 + f B_L1)(u + t_i e1)``, each
   ``B_L`` the level's periodic cubic B-spline (16 coefficients).
3. **Terms** (:func:`_filter_kernel`, which runs all three per pixel): the stored entries of bin ``(a, L0, E)``, each
   ``(S_k(J) - ((1 - f) R_L0(k) + f R_L1(k)) Q(p_k)) (Re c cos phi - Im c sin phi)``:
   what the base gives frequency ``k`` replaced by its exact Gaussian response. ``Q`` is
   the probes' response at ``p_k = e1 . omega_k``; ``R_L`` the level's (docs/spline.md §1).

``band="exact"`` evaluates step 2 as the levels' exact in-band content times ``Q``
(no B-spline images): with every frequency stored the filter is then the band-limited
truth itself (a verification mode, O(band) per pixel).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from fourtex._kernels.bilinear import store4, wrap_index
from fourtex._kernels.fastmath import exp_neg, sincos
from fourtex._kernels.simd import lane, load4, zeros4
from fourtex._kernels.threads import for_row_blocks
from fourtex.core.levels import level_sizes
from fourtex.preprocess.freqsets import candidates
from fourtex.preprocess.spectrum import dft2
from fourtex.preprocess.spline import (
    band_image,
    elongation_class,
    level_variances,
    probe_config,
    response_tables,
    spline_coefficients,
)
from fourtex.sampling.filters.common import pack_levels
from fourtex.sampling.footprint import footprint_row

__all__ = ["sample_fourier_spline", "spline_kernel_data", "SPLINE_OPTIONS"]

#: Pre-processing options that select the spline scheme's in-memory data (``fourier_data``).
SPLINE_OPTIONS = ("scheme", "gamma0", "gamma", "lod_shift", "budget", "terms", "probes", "anisotropy")


class _Base(NamedTuple):
    """The coefficient pyramid as the kernels read it.

    data : (P, 4) coefficients, packed level after level, channels zero-padded to 4; offsets : (n_levels + 1,) int64;
    widths, heights : (n_levels,) int64; scale : (n_levels, 2) float64, ``W_L / W`` and
    ``H_L / H`` (level texels per level-0 texel); variances : (n_levels, 2) float64 the
    prefilter variances (level-0 texels squared).
    """

    data: np.ndarray
    offsets: np.ndarray
    widths: np.ndarray
    heights: np.ndarray
    scale: np.ndarray
    variances: np.ndarray


class _Sets(NamedTuple):
    """The entries as the terms kernel reads them (data dtype unless noted).

    omega : (2, M) angular frequencies (x row, then y row); re, im : (M, C);
    r0, r1 : (M,) responses of the entry's bin level and the next one; offsets :
    (B + 1,) int64; rows : (A, n_levels, E) int64 bin of (sector, level, elongation).
    """

    omega: np.ndarray
    re: np.ndarray
    im: np.ndarray
    r0: np.ndarray
    r1: np.ndarray
    offsets: np.ndarray
    rows: np.ndarray


class _Geometry(NamedTuple):
    """Per-pixel footprint and base (N rows): ok, sector, E, L0, L1, count (int64 but ok);
    frac, spacing, ex, ey (major axis), u, v (wrapped level-0 coordinates) float64;
    coef, weights (N, max_probes) float64: the probes' Chebyshev coefficients and weights."""

    ok: np.ndarray
    sector: np.ndarray
    E: np.ndarray
    L0: np.ndarray
    L1: np.ndarray
    count: np.ndarray
    frac: np.ndarray
    spacing: np.ndarray
    ex: np.ndarray
    ey: np.ndarray
    u: np.ndarray
    v: np.ndarray
    coef: np.ndarray
    weights: np.ndarray


class _Setup(NamedTuple):
    """Scalars of the geometry kernel: ``2 sigma``, levels, sectors, size, the base's LOD shift,
    anisotropy and most probes."""

    k2s: float
    n_levels: int
    angles: int
    width: int
    height: int
    shift: float
    anisotropy: float
    probes: int


def spline_kernel_data(texture, key, data, dtype):
    """``(_Base, _Sets)`` of a spline bundle or in-memory result, cached on the texture per data ``key`` and dtype
    (``Texture.derived``; ``key`` as :func:`fourtex.sampling.filters.fourier.fourier_source` gives it)."""
    return texture.derived(("spline", key, np.dtype(dtype).str), lambda: _kernel_data(data, dtype))


def _kernel_data(data, dtype):
    base_p = data.spline
    h, w = data.levels[0].shape[:2]
    coefs = [spline_coefficients(lv) for lv in data.levels]
    packed = pack_levels(coefs, dtype, lanes=4)
    scale = np.array([[wl / w, hl / h] for wl, hl in level_sizes(w, h)])
    base = _Base(packed.data, packed.offsets, packed.widths, packed.heights, scale,
                 level_variances(w, h, base_p.gammas))
    sets = data.sets
    n_levels = len(data.levels)
    rx, ry = response_tables(w, h, base_p.gammas)
    level = np.repeat(np.array([L for _, L, _ in sets.bins], np.int64), sets.count)
    nxt = np.minimum(level + 1, n_levels - 1)
    cx, cy = np.mod(sets.kx, w), np.mod(sets.ky, h)
    omega = np.zeros((2, sets.entries), dtype=dtype)
    omega[0] = 2.0 * np.pi * sets.kx / w
    omega[1] = 2.0 * np.pi * sets.ky / h
    rows = -np.ones((data.params.angles, n_levels, base_p.elongations), np.int64)
    for r, (a, L, E) in enumerate(sets.bins):
        rows[a, L, E] = r
    packed_sets = _Sets(omega, np.ascontiguousarray(sets.coef.real, dtype), np.ascontiguousarray(sets.coef.imag, dtype),
                        (rx[level, cx] * ry[level, cy]).astype(dtype), (rx[nxt, cx] * ry[nxt, cy]).astype(dtype),
                        sets.offsets, rows)
    return base, packed_sets


@numba.njit(cache=True, inline="always")
def _pixel(s, t, J, n, var, st, coef, weights):
    """Footprint and base of lookup ``n`` (module docstring, step 1); fills ``coef``, ``weights``.

    Returns ``(ok, sector, E, L0, L1, count, frac, spacing, ex, ey, u, v)``; a row with
    non-finite ``s``, ``t`` or ``J`` is not ok and gets the identity's footprint, so the
    arithmetic stays finite.
    """
    a = J[n, 0, 0] * st.k2s
    b = J[n, 0, 1] * st.k2s
    c = J[n, 1, 0] * st.k2s
    d = J[n, 1, 1] * st.k2s
    jok = np.isfinite(a) and np.isfinite(b) and np.isfinite(c) and np.isfinite(d)
    if not jok:
        a, b, c, d = 1.0, 0.0, 0.0, 1.0
    fr = footprint_row(a, b, c, d, float(st.n_levels - 1), st.angles, 0.0)
    l1, l2, ex, ey, sec = fr[0], fr[1], fr[2], fr[3], fr[8]
    ok = jok and np.isfinite(s[n]) and np.isfinite(t[n])
    L0, L1, frac, count, spacing = probe_config(l1, l2, ex, ey, st.shift, var, st.anisotropy, st.probes,
                                                coef, weights)
    wf = float(st.width)
    hf = float(st.height)
    sw = s[n] - np.floor(s[n]) if ok else 0.0
    tw = t[n] - np.floor(t[n]) if ok else 0.0
    x = sw * wf - 0.5
    y = tw * hf - 0.5
    return (ok, sec, elongation_class(l1, l2), L0, L1, count, frac, spacing, ex, ey,
            x + wf if x < 0 else x, y + hf if y < 0 else y)


@numba.njit(cache=True, nogil=True)
def _geometry_kernel(s, t, J, var, st, g):
    """Fill the :class:`_Geometry` ``g`` of lookups ``s, t`` (N,), ``J`` (N, 2, 2) float64 (:func:`_pixel`)."""
    for n in range(s.shape[0]):
        (g.ok[n], g.sector[n], g.E[n], g.L0[n], g.L1[n], g.count[n], g.frac[n], g.spacing[n], g.ex[n], g.ey[n],
         g.u[n], g.v[n]) = _pixel(s, t, J, n, var, st, g.coef[n], g.weights[n])


@numba.njit(cache=True, inline="always")
def _cubic_weights(t, sixth, three, four):
    """The four uniform cubic B-spline weights of taps ``-1, 0, 1, 2`` at fraction ``t`` in [0, 1).

    ``sixth``, ``three``, ``four`` are the constants in ``t``'s dtype (float32 stays float32).
    """
    s = four - three - t
    t2 = t * t
    t3 = t2 * t
    return (s * s * s * sixth, (three * t3 - (three + three) * t2 + four) * sixth,
            (three * (t2 - t3 + t) + (four - three)) * sixth, t3 * sixth)


@numba.njit(cache=True, inline="always")
def _wrap(x, n):
    """``x`` wrapped into ``[0, n)`` (float64; any finite ``x``; 0 where rounding leaves the range,
    which happens only for ``|x|`` beyond ``2^53 n``, where no position is meaningful)."""
    y = x - math.floor(x / n) * n
    return y if 0.0 <= y < n else 0.0


@numba.njit(cache=True, inline="always")
def _spline_tap(data, off, wl, hl, sx, sy, pu, pv, wt):
    """``wt * B(pu, pv)`` of one level as four lanes (level-0 coordinates in float64; data dtype otherwise).

    The level is rows ``off .. off + wl hl`` of the padded ``(P, 4)`` coefficients ``data``
    (:mod:`fourtex._kernels.simd`), ``sx, sy`` its texels per level-0 texel. 16
    coefficients: four rows of four, each one 4-lane load. Positions inside the level and
    taps away from its edges (nearly all) skip the periodic wrap: 1.7x faster than
    wrapping every index, the same bits.
    """
    fwl = float(wl)
    fhl = float(hl)
    x = (pu + 0.5) * sx - 0.5
    y = (pv + 0.5) * sy - 0.5
    if not (0.0 <= x < fwl):
        x = _wrap(x, fwl)
    if not (0.0 <= y < fhl):
        y = _wrap(y, fhl)
    ix = int(x)
    iy = int(y)
    ty = data.dtype.type
    sixth, three, four = ty(1.0 / 6.0), ty(3.0), ty(4.0)
    wx0, wx1, wx2, wx3 = _cubic_weights(ty(x - ix), sixth, three, four)
    wy0, wy1, wy2, wy3 = _cubic_weights(ty(y - iy), sixth, three, four)
    if ix >= 1 and ix + 2 < wl:
        k0 = 4 * (ix - 1)
        k1 = k0 + 4
        k2 = k0 + 8
        k3 = k0 + 12
    else:
        k0 = 4 * wrap_index(ix - 1, wl)
        k1 = 4 * ix
        k2 = 4 * wrap_index(ix + 1, wl)
        k3 = 4 * wrap_index(ix + 2, wl)
    stride = 4 * wl
    if iy >= 1 and iy + 2 < hl:
        r0 = 4 * off + (iy - 1) * stride
        r1 = r0 + stride
        r2 = r1 + stride
        r3 = r2 + stride
    else:
        r0 = 4 * off + wrap_index(iy - 1, hl) * stride
        r1 = 4 * off + iy * stride
        r2 = 4 * off + wrap_index(iy + 1, hl) * stride
        r3 = 4 * off + wrap_index(iy + 2, hl) * stride
    s0 = (wx0 * load4(data, r0 + k0) + wx1 * load4(data, r0 + k1) + wx2 * load4(data, r0 + k2)
          + wx3 * load4(data, r0 + k3))
    s1 = (wx0 * load4(data, r1 + k0) + wx1 * load4(data, r1 + k1) + wx2 * load4(data, r1 + k2)
          + wx3 * load4(data, r1 + k3))
    s2 = (wx0 * load4(data, r2 + k0) + wx1 * load4(data, r2 + k1) + wx2 * load4(data, r2 + k2)
          + wx3 * load4(data, r2 + k3))
    s3 = (wx0 * load4(data, r3 + k0) + wx1 * load4(data, r3 + k1) + wx2 * load4(data, r3 + k2)
          + wx3 * load4(data, r3 + k3))
    return (wy0 * wt) * s0 + (wy1 * wt) * s1 + (wy2 * wt) * s2 + (wy3 * wt) * s3


#: Rows per parallel block of the base and terms kernels.
_BLOCK = 256


class _Pixels(NamedTuple):
    """Per-pixel inputs of :func:`_filter_kernel`: s, t (N,) and J (N, 2, 2) float64; Jd, J in the
    data dtype; and the float64 rows of ``fourtex.sampling.filters.fourier._kernel_jacobian``
    (widx, Jw, scale)."""

    s: np.ndarray
    t: np.ndarray
    J: np.ndarray
    Jd: np.ndarray
    widx: np.ndarray
    Jw: np.ndarray
    scale: np.ndarray


class _Run(NamedTuple):
    """Scalars of :func:`_filter_kernel`: terms used per bin, ``sigma^2 / 2`` and whether to add the base
    (False: the caller added the exact one, ``band="exact"``)."""

    n_use: int
    half_s2: float
    with_base: bool


#: Rows per parallel block of the filter kernel.
_BLOCK = 256


# long: geometry, base and terms stay in the block loop that owns its buffers (the module
# docstring's steps; docs/choices.md "Kernel arguments")
@numba.njit(cache=True, parallel=True, error_model="numpy")
def _filter_kernel(base, sets, px, st, var, run, out):
    """``out[n] += base + sum_k (S_k - Rb_k Q_k) (Re c_k cos phi_k - Im c_k sin phi_k)`` (module docstring).

    One pass over the pixels, in parallel blocks: the footprint and probes
    (:func:`_pixel`), the base, then the terms of bin ``(a, L0, E)`` in loops LLVM
    vectorises (docs/performance.md): the Gaussian responses, the probes'
    ``cos(spacing p / 2)`` and the phases (``exp_neg``, ``sincos``); the probes'
    response by the Chebyshev recurrence, one order at a time over all terms; the
    factors; then the coefficients accumulated in term order. With one probe (``Q = 1``)
    the first pass computes the factors itself.
    """
    omega, re, im, r0, r1, bin_start, rows = sets.omega, sets.re, sets.im, sets.r0, sets.r1, sets.offsets, sets.rows
    s, t, J, Jd, widx, Jw, jscale = px.s, px.t, px.J, px.Jd, px.widx, px.Jw, px.scale
    data, offsets, widths, heights, scale = base.data, base.offsets, base.widths, base.heights, base.scale
    n_use = run.n_use
    nch = out.shape[1]
    ty = out.dtype.type
    one = ty(1.0)
    two = ty(2.0)
    z = one - one
    nh = -run.half_s2
    N = out.shape[0]
    P = st.probes
    for blk in numba.prange((N + _BLOCK - 1) // _BLOCK):
        coef = np.empty(P)
        weights = np.empty(P)
        bc = np.empty(n_use, dtype=out.dtype)
        bs = np.empty(n_use, dtype=out.dtype)
        bk = np.empty(n_use, dtype=out.dtype)
        bx = np.empty(n_use, dtype=out.dtype)
        t0 = np.empty(n_use, dtype=out.dtype)
        t1 = np.empty(n_use, dtype=out.dtype)
        qq = np.empty(n_use, dtype=out.dtype)
        for n in range(blk * _BLOCK, min(N, (blk + 1) * _BLOCK)):
            ok, sector, E, L0, L1, count, frac, spacing, ex, ey, un, vn = _pixel(s, t, J, n, var, st, coef, weights)
            if not ok:
                continue
            a0 = out[n, 0]
            a1 = out[n, 1] if nch > 1 else z
            a2 = out[n, 2] if nch > 2 else z
            a3 = out[n, 3] if nch > 3 else z
            if run.with_base:  # sum_i w_i ((1 - f) B_L0 + f B_L1)(u + t_i e1), four lanes
                o0, w0, h0, x0, y0 = offsets[L0], widths[L0], heights[L0], scale[L0, 0], scale[L0, 1]
                o1, w1, h1, x1, y1 = offsets[L1], widths[L1], heights[L1], scale[L1, 0], scale[L1, 1]
                acc = zeros4(z)
                for i in range(count):
                    t_i = (i - 0.5 * (count - 1)) * spacing
                    pu = un + t_i * ex
                    pv = vn + t_i * ey
                    acc += _spline_tap(data, o0, w0, h0, x0, y0, pu, pv, ty((1.0 - frac) * weights[i]))
                    if frac > 0.0:
                        acc += _spline_tap(data, o1, w1, h1, x1, y1, pu, pv, ty(frac * weights[i]))
                a0 += lane(acc, 0)
                a1 += lane(acc, 1)
                a2 += lane(acc, 2)
                a3 += lane(acc, 3)
            r = rows[sector, L0, E]
            m = 0
            if r >= 0 and n_use > 0:
                m = min(bin_start[r + 1] - bin_start[r], n_use)
            if m > 0:
                start = bin_start[r]
                f = ty(frac)
                f0 = one - f
                exd = ty(ex)
                eyd = ty(ey)
                hs = ty(0.5 * spacing)
                ox_ = omega[0, start:start + m]
                oy_ = omega[1, start:start + m]
                wi = widx[n]
                r0_ = r0[start:start + m]
                r1_ = r1[start:start + m]
                if wi < 0 and count == 1:  # one probe (most small footprints): Q = 1, one pass
                    j00, j01, j10, j11 = Jd[n, 0, 0], Jd[n, 0, 1], Jd[n, 1, 0], Jd[n, 1, 1]
                    for i in range(m):
                        ox = ox_[i]
                        oy = oy_[i]
                        p = j00 * ox + j10 * oy
                        q = j01 * ox + j11 * oy
                        fac = ty(exp_neg(np.float64(nh * (p * p + q * q)))) - (f0 * r0_[i] + f * r1_[i])
                        sn, cs = sincos(np.float64(ox * un + oy * vn))
                        bc[i] = ty(cs) * fac
                        bs[i] = ty(sn) * fac
                elif wi < 0:
                    j00, j01, j10, j11 = Jd[n, 0, 0], Jd[n, 0, 1], Jd[n, 1, 0], Jd[n, 1, 1]
                    for i in range(m):  # Gaussian responses, probe angles and phases
                        ox = ox_[i]
                        oy = oy_[i]
                        p = j00 * ox + j10 * oy
                        q = j01 * ox + j11 * oy
                        bk[i] = ty(exp_neg(np.float64(nh * (p * p + q * q))))
                        _, cx = sincos(np.float64(hs * (exd * ox + eyd * oy)))
                        bx[i] = ty(cx)
                        sn, cs = sincos(np.float64(ox * un + oy * vn))
                        bc[i] = ty(cs)
                        bs[i] = ty(sn)
                else:  # a wide row: J^T omega in float64, the bounding undone
                    w00, w01, w10, w11 = Jw[wi, 0, 0], Jw[wi, 0, 1], Jw[wi, 1, 0], Jw[wi, 1, 1]
                    c0 = jscale[wi, 0]
                    c1 = jscale[wi, 1]
                    for i in range(m):
                        ox = ox_[i]
                        oy = oy_[i]
                        p = (w00 * np.float64(ox) + w10 * np.float64(oy)) * c0
                        q = (w01 * np.float64(ox) + w11 * np.float64(oy)) * c1
                        bk[i] = ty(exp_neg(nh * (p * p + q * q)))
                        _, cx = sincos(np.float64(hs * (exd * ox + eyd * oy)))
                        bx[i] = ty(cx)
                        sn, cs = sincos(np.float64(ox * un + oy * vn))
                        bc[i] = ty(cs)
                        bs[i] = ty(sn)
                if wi < 0 and count == 1:
                    pass  # factors already applied
                elif count == 1:
                    for i in range(m):
                        qq[i] = one
                else:  # Q = sum_m coef[m] T_m(cx), the recurrence one order at a time
                    a0c = ty(coef[0])
                    a1c = ty(coef[1])
                    for i in range(m):
                        t0[i] = one
                        t1[i] = bx[i]
                        qq[i] = a0c + a1c * bx[i]
                    for order in range(2, count):
                        ac = ty(coef[order])
                        for i in range(m):
                            tn = two * bx[i] * t1[i] - t0[i]
                            qq[i] += ac * tn
                            t0[i] = t1[i]
                            t1[i] = tn
                if not (wi < 0 and count == 1):
                    for i in range(m):  # the factors
                        fac = bk[i] - (f0 * r0_[i] + f * r1_[i]) * qq[i]
                        bc[i] *= fac
                        bs[i] *= fac
                for i in range(m):  # the sums in term order
                    e = start + i
                    cp = bc[i]
                    sp = bs[i]
                    a0 += re[e, 0] * cp - im[e, 0] * sp
                    if nch > 1:
                        a1 += re[e, 1] * cp - im[e, 1] * sp
                        if nch > 2:
                            a2 += re[e, 2] * cp - im[e, 2] * sp
                            if nch > 3:
                                a3 += re[e, 3] * cp - im[e, 3] * sp
            store4(out, n, a0, a1, a2, a3)


def _geometry(data, s, t, J, sigma):
    """The :class:`_Geometry` of every lookup (row blocks on all cores, the same bits as one call)."""
    h, w = data.levels[0].shape[:2]
    base_p = data.spline
    N = s.shape[0]
    P = base_p.probes
    g = _Geometry(np.empty(N, np.bool_), *(np.empty(N, np.int64) for _ in range(5)),
                  *(np.empty(N) for _ in range(6)), np.empty((N, P)), np.empty((N, P)))
    st = _Setup(2.0 * sigma, len(data.levels), int(data.params.angles), w, h, float(base_p.lod_shift),
                float(base_p.anisotropy), P)
    var = level_variances(w, h, base_p.gammas)
    Jc = np.ascontiguousarray(J)

    def run(a, b):
        _geometry_kernel(s[a:b], t[a:b], Jc[a:b], var, st, _Geometry(*(x[a:b] for x in g)))

    for_row_blocks(run, N)
    return g


def _exact_base(data, g, out, dtype):
    """The base as the levels' exact in-band content times the probes' response (verification mode)."""
    h, w = data.levels[0].shape[:2]
    for level in range(len(data.levels)):
        wgt = np.where(g.L0 == level, 1.0 - g.frac, 0.0) + np.where((g.L1 == level) & (g.L1 != g.L0), g.frac, 0.0)
        sel = np.flatnonzero(g.ok & (wgt > 0))
        if sel.size == 0:
            continue
        kx, ky, c = _band_content(data, level)
        if kx.size == 0:
            continue
        ox, oy = 2 * np.pi * kx / w, 2 * np.pi * ky / h
        for chunk in np.array_split(sel, max(1, sel.size * kx.size // 4_000_000)):
            pe = g.ex[chunk, None] * ox + g.ey[chunk, None] * oy
            q = np.zeros(pe.shape)
            for i in range(g.weights.shape[1]):
                t = (i - 0.5 * (g.count[chunk, None] - 1)) * g.spacing[chunk, None]
                q += g.weights[chunk, i, None] * np.cos(t * pe)
            phi = g.u[chunk, None] * ox + g.v[chunk, None] * oy
            val = (q * np.cos(phi)) @ c.real - (q * np.sin(phi)) @ c.imag
            out[chunk] += (wgt[chunk, None] * val).astype(dtype)


def _band_content(data, level):
    """Frequencies ``kx, ky`` (M,) and real-cosine coefficients ``c_k R_L(k)`` (M, C) that a level's spline holds."""
    h, w = data.levels[0].shape[:2]
    img = band_image(spline_coefficients(data.levels[level]), (h, w))
    c = candidates(dft2(img), w)
    keep = np.flatnonzero(c.amp > 0)
    return c.kx[keep], c.ky[keep], c.coef(keep)


# long: the fourier record's checked arguments and its Jacobian split, passed through as keywords
def sample_fourier_spline(texture, key, data, s, t, J, *, sigma: float, dtype, frequencies: int | None,
                          jacobian, band: str = "trilinear"):
    """The spline scheme's filter (module docstring); arguments already checked by ``fourier``.

    ``key`` is the data's cache key (:func:`fourtex.sampling.filters.fourier.fourier_source`).

    ``jacobian`` is ``(Jd, widx, Jw, scale)``, J as the terms read it
    (``fourtex.sampling.filters.fourier._kernel_jacobian``: huge rows in float64).

    Returns
    -------
    ndarray (N, C) float64
        Rows with non-finite s, t or J are 0.
    """
    h, w = data.levels[0].shape[:2]
    nch = data.levels[0].shape[2]
    out = np.zeros((s.shape[0], nch), dtype=dtype)
    base, sets = spline_kernel_data(texture, key, data, dtype)
    if band == "exact":
        _exact_base(data, _geometry(data, s, t, J, sigma), out, dtype)
    count = np.diff(sets.offsets)
    most = int(count.max(initial=0))
    n_use = most if frequencies is None else min(int(frequencies), most)
    base_p = data.spline
    st = _Setup(2.0 * sigma, len(data.levels), int(data.params.angles), w, h, float(base_p.lod_shift),
                float(base_p.anisotropy), int(base_p.probes))
    _filter_kernel(base, sets, _Pixels(s, t, np.ascontiguousarray(J), *jacobian), st, base.variances,
                   _Run(n_use, 0.5 * sigma * sigma, band != "exact"), out)
    return out.astype(np.float64)
