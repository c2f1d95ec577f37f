"""The optimised trilinear and Fourier kernels against the arithmetic they replaced (issue 12).

``trilinear`` fuses its level selection into the kernel; ``fourier`` fuses its per-pixel
geometry and evaluates its terms in two vectorised passes (docs/performance.md). The
references below are numpy versions of the previous pipeline, written from its steps
(``footprint()``, ``wrap_unit``, the bilinear formula, libm-style ``exp``/``cos``/``sin``
per term), not calls into the kernels: trilinear must match bit for bit, Fourier within
the bound docs/performance.md states.
"""

from __future__ import annotations

import numpy as np
import pytest

from fourtex.sampling.filters import sample
from fourtex.sampling.filters.fourier import fourier_data
from fourtex.sampling.footprint import footprint, wrap_unit
from fourtex.sampling.texture import Texture


def _hard_rows(n, seed):
    """Random footprints over 80 binary orders of magnitude plus the hard cases: NaN,
    inf, zero and float32-limit Jacobians, coordinates at 2**63, 1e300, -1e-20, 1 - 2**-53."""
    rng = np.random.default_rng(seed)
    J = rng.normal(0, 1, (n, 2, 2)) * np.exp2(rng.uniform(-40, 40, (n, 1, 1)))
    J[::50] = np.nan
    J[1::50] = 0
    J[2::50, 0] = 1e300
    J[3::50] = 3.5e38
    J[4::50] = np.inf
    J[5::50, 1] = -1e308
    J[14::50] = np.diag([1e-9, 1e9])
    s = rng.uniform(-1e7, 1e7, n)
    t = rng.uniform(-3, 3, n)
    s[6::50] = np.inf
    s[7::50] = 2.0**63
    t[8::50] = 1e300
    s[9::50] = -1e-20
    t[10::50] = -(2.0**-60)
    s[11::50] = np.nan
    s[12::50] = 1 - 2.0**-53
    t[13::50] = -1e-300
    return s, t, J


def _np_bilinear(level, x, y, wt, dtype):
    """wt * bilinear(level, x, y) the way the previous kernel computed it, in ``dtype``."""
    h, w, C = level.shape
    data = level.reshape(-1, C).astype(dtype)
    wf, hf = dtype(w), dtype(h)
    x = x - np.floor(x / wf) * wf
    y = y - np.floor(y / hf) * hf
    fx0, fy0 = np.floor(x), np.floor(y)
    fx, fy = (x - fx0)[:, None], (y - fy0)[:, None]
    ix, iy = fx0.astype(np.int64), fy0.astype(np.int64)
    ix = np.where(ix >= w, ix - w, ix)
    iy = np.where(iy >= h, iy - h, iy)
    ix1 = np.where(ix + 1 == w, 0, ix + 1)
    iy1 = np.where(iy + 1 == h, 0, iy + 1)
    t00, t01 = data[iy * w + ix], data[iy * w + ix1]
    t10, t11 = data[iy1 * w + ix], data[iy1 * w + ix1]
    top = t00 + fx * (t01 - t00)
    bot = t10 + fx * (t11 - t10)
    return wt[:, None] * (top + fy * (bot - top))


def _np_trilinear(levels, sw, tw, lod, ok, dtype):
    """The previous trilinear kernel: levels floor(lod) and floor(lod) + 1 blended by frac."""
    sw, tw, lod = (np.where(ok, a, 0).astype(dtype) for a in (sw, tw, lod))
    nl = len(levels)
    fl = np.floor(lod)
    L0 = fl.astype(np.int64)
    f = lod - fl
    last = L0 >= nl - 1
    L0 = np.where(last, nl - 1, L0)
    f = np.where(last, lod - lod, f)
    L1 = np.minimum(L0 + 1, nl - 1)
    out = np.zeros((sw.shape[0], levels[0].shape[2]), dtype)
    half, one = dtype(0.5), dtype(1.0)
    for L, lv in enumerate(levels):
        h, w = lv.shape[:2]
        for sel, wt in ((ok & (L0 == L), one - f), (ok & (L1 == L) & (f > 0), f)):
            idx = np.flatnonzero(sel)
            if idx.size:
                out[idx] += _np_bilinear(lv, sw[idx] * dtype(w) - half, tw[idx] * dtype(h) - half, wt[idx], dtype)
    return out


_TEXTURES = {
    "rgb 64x48": Texture(np.random.default_rng(1).random((48, 64, 3))),
    "rgba 37x23": Texture(np.random.default_rng(2).random((23, 37, 4))),
    "grey 1x5": Texture(np.random.default_rng(3).random((1, 5, 1))),
}


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("tex", sorted(_TEXTURES))
@pytest.mark.parametrize("sigma", [0.5, 0.7])
def test_fused_trilinear_is_bit_identical_to_the_separate_steps(tex, precision, sigma):
    texture = _TEXTURES[tex]
    dtype = np.dtype(precision).type
    s, t, J = _hard_rows(5000, 4)
    levels = texture.box_levels()
    fp = footprint(J * (2.0 * sigma), n_levels=len(levels))
    ok = fp.valid & np.isfinite(s) & np.isfinite(t)
    want = _np_trilinear(levels, wrap_unit(s), wrap_unit(t), fp.lod, ok, dtype).astype(np.float64)
    got = sample("trilinear", texture, s, t, J, sigma=sigma, precision=precision)
    assert np.array_equal(got, want)


def _np_fourier(texture, s, t, J, sigma, n_use, dtype):
    """The previous ``fourier`` pipeline in numpy: footprint(), the harsh trilinear part,
    then each bin's terms with numpy's exp/cos/sin, in float64."""
    data = fourier_data(texture, {})
    levels, sets = data.levels, data.sets
    nl, K = len(levels), data.params.fourier_from_level
    fp = footprint(J * (2.0 * sigma), n_levels=nl, n_angles=data.params.angles)
    ok = fp.valid & np.isfinite(s) & np.isfinite(t)
    lod = np.where(ok, fp.lod, 0.0)
    sub = np.floor(np.log2(fp.l2))
    L0 = np.floor(lod).astype(np.int64)
    L1 = np.minimum(L0 + 1, nl - 1)
    frac = lod - L0
    sw, tw = np.where(ok, wrap_unit(s), 0.0), np.where(ok, wrap_unit(t), 0.0)
    out = _np_trilinear(levels, sw, tw, lod, ok, dtype).astype(np.float64)
    h, w = levels[0].shape[:2]
    u, v = np.mod(sw * w - 0.5, w), np.mod(tw * h - 0.5, h)
    rows = -np.ones((data.params.angles, nl, nl), np.int64)
    for r, (a, L, S) in enumerate(sets.bins):
        rows[a, L, S] = r
    Jb = J.copy()
    Jb[~ok] = 0.0
    for L, wgt, first in ((L0, 1.0 - frac, True), (L1, frac, False)):
        S = np.clip(sub, 0, L).astype(np.int64)
        r = rows[fp.sector, L, S]
        use = ok & (L >= K) & (wgt > 0) & (r >= 0) & (True if first else (L1 != L0))
        idx = np.flatnonzero(use)
        if not idx.size:
            continue
        r = r[idx]
        m = np.minimum(sets.count[r], n_use)
        i = np.arange(min(n_use, sets.kx.shape[1]))
        live = i[None, :] < m[:, None]
        ox, oy = 2 * np.pi * sets.kx[r][:, i] / w, 2 * np.pi * sets.ky[r][:, i] / h
        p = Jb[idx, 0, 0, None] * ox + Jb[idx, 1, 0, None] * oy
        q = Jb[idx, 0, 1, None] * ox + Jb[idx, 1, 1, None] * oy
        with np.errstate(over="ignore", invalid="ignore"):
            sk = np.where(live, wgt[idx, None] * np.exp(-0.5 * sigma * sigma * (p * p + q * q)), 0.0)
        phi = ox * u[idx, None] + oy * v[idx, None]
        coef = sets.coef[r][:, i]
        out[idx] += np.einsum("ni,nic->nc", sk * np.cos(phi), coef.real) - np.einsum(
            "ni,nic->nc", sk * np.sin(phi), coef.imag)
    return out, ok


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_two_pass_fourier_terms_within_the_stated_bound(precision):
    rng = np.random.default_rng(5)
    texture = Texture(rng.random((64, 64, 3)) ** 2)
    s, t, J = _hard_rows(4000, 6)
    # finite, moderate footprints, where the terms matter (the hard rows cover the rest)
    s[::3] = rng.uniform(-2, 2, s[::3].size)
    J[::3] = rng.normal(0, 1, (s[::3].size, 2, 2)) * np.exp2(rng.uniform(-1, 5, (s[::3].size, 1, 1)))
    for n_use in (8, 64):
        got = sample("fourier", texture, s, t, J, frequencies=n_use, precision=precision)
        want, ok = _np_fourier(texture, s, t, J, 0.5, n_use, np.dtype(precision).type)
        assert np.all(got[~ok] == 0)
        # docs/performance.md: float64 within 2.2e-16 per term and coefficient (numpy's own
        # exp/cos/sin are within an ulp of libm); float32 within a few float32 ulps per
        # term (float32 phases, products and sums in both).
        scale = np.abs(texture.pixels).max()
        tol = (4e-16 if precision == "float64" else 4e-7) * n_use * scale * 4
        assert np.abs(got - want).max() <= tol, (precision, n_use, np.abs(got - want).max())
        # the terms did contribute: the MIP part alone differs far more than the bound
        mip = sample("fourier", texture, s, t, J, frequencies=0, precision=precision)
        assert np.abs(mip - want).max() > 100 * tol
