"""Four-lane vectors and the lane-wise bilinear tap: the same bits as the scalar operations."""

import numpy as np
import pytest
from numba import njit

from fourtex._kernels.bilinear import tap4
from fourtex._kernels.simd import lane, load4, splat4, zeros4
from fourtex.sampling.filters.common import pack_levels

DTYPES = [np.float64, np.float32]


@njit
def _ops(data, a, b, w):
    """Per row r: lanes of u + v, u - v, u * v, w[r] * u, splat4(w[r]), zeros4 (u = row r of a, v of b)."""
    n = a.shape[0]
    out = np.empty((6, n, 4), dtype=a.dtype)
    for r in range(n):
        u = load4(a, 4 * r)
        v = load4(b, 4 * r)
        s = u + v
        d = u - v
        p = u * v
        q = w[r] * u
        z = splat4(w[r])
        o = zeros4(w[r])
        for c in range(4):
            out[0, r, c] = lane(s, c)
            out[1, r, c] = lane(d, c)
            out[2, r, c] = lane(p, c)
            out[3, r, c] = lane(q, c)
            out[4, r, c] = lane(z, c)
            out[5, r, c] = lane(o, c)
    return out


def _specials(rng, n, dtype):
    x = rng.standard_normal((n, 4)) * 10.0 ** rng.uniform(-30, 30, (n, 4))
    x.flat[:12] = [0.0, -0.0, np.inf, -np.inf, np.nan, 1e-310, -1e-310, 3.4e38, -3.4e38, 1.0, -1.0, 2.0 ** -149]
    return x.astype(dtype)


@pytest.mark.parametrize("dtype", DTYPES)
def test_lane_operations_are_the_scalar_ieee_operations(dtype):
    rng = np.random.default_rng(0)
    a, b = _specials(rng, 500, dtype), _specials(rng, 500, dtype)[::-1].copy()
    w = _specials(rng, 500, dtype)[:, 0].copy()
    with np.errstate(all="ignore"):
        want = [a + b, a - b, a * b, w[:, None] * a, np.repeat(w[:, None], 4, 1), np.zeros_like(a)]
    got = _ops(a.reshape(-1, 4), a, b, w)
    for g, e in zip(got, want, strict=True):
        np.testing.assert_array_equal(g.view(np.uint8), e.view(np.uint8))  # bits, NaNs and signed zeros too


@njit
def _taps(data, off, w, h, ix, iy, qx, qy, wt):
    out = np.empty((ix.shape[0], 4), dtype=data.dtype)
    for n in range(ix.shape[0]):
        v = tap4(data, off, w, h, ix[n], iy[n], qx[n], qy[n], wt[n])
        for c in range(4):
            out[n, c] = lane(v, c)
    return out


def _tap_scalar(level, ix, iy, qx, qy, wt):
    """tap4 in numpy, one channel at a time, in the documented operation order."""
    h, w, _ = level.shape
    fx, fy = np.floor(qx), np.floor(qy)
    tx, ty = qx - fx, qy - fy
    jx = (ix + fx.astype(np.int64)) % w
    jy = (iy + fy.astype(np.int64)) % h
    jx1, jy1 = (jx + 1) % w, (jy + 1) % h
    wy1 = wt * ty
    wy0 = wt - wy1
    w01 = wy0 * tx
    w00 = wy0 - w01
    w11 = wy1 * tx
    w10 = wy1 - w11
    return (w00[:, None] * level[jy, jx] + w01[:, None] * level[jy, jx1] + w10[:, None] * level[jy1, jx]
            + w11[:, None] * level[jy1, jx1])


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("channels", [1, 3, 4])
def test_tap4_equals_the_scalar_bilinear_bit_for_bit(dtype, channels):
    rng = np.random.default_rng(channels)
    first = rng.random((3, 5, channels))
    level = rng.random((7, 9, channels))
    packed = pack_levels([first, level], dtype, lanes=4)  # the tapped level is the second
    n = 4000
    ix = rng.integers(-40, 40, n)
    iy = rng.integers(-40, 40, n)
    ix[:3] = [2 ** 40, -(2 ** 40), 8]  # far outside the level: wrapped
    qx = rng.uniform(-3, 3, n).astype(dtype)
    qy = rng.uniform(-3, 3, n).astype(dtype)
    wt = rng.uniform(0, 2, n).astype(dtype)
    got = _taps(packed.data, int(packed.offsets[1]), 9, 7, ix, iy, qx, qy, wt)
    want = _tap_scalar(level.astype(dtype), ix, iy, qx, qy, wt)
    np.testing.assert_array_equal(got[:, :channels], want)
    np.testing.assert_array_equal(got[:, channels:], 0)  # zero-padded lanes stay zero


def test_pack_levels_pads_channels_to_lanes():
    lv = [np.arange(24.0).reshape(2, 4, 3), np.arange(6.0).reshape(1, 2, 3)]
    p = pack_levels(lv, np.float32, lanes=4)
    assert p.data.shape == (10, 4) and p.data.dtype == np.float32
    np.testing.assert_array_equal(p.data[:, :3], pack_levels(lv, np.float32).data)
    np.testing.assert_array_equal(p.data[:, 3], 0)
    with pytest.raises(ValueError, match="lanes must be >= the 3 channels"):
        pack_levels(lv, lanes=2)
