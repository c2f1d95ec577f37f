"""The vectorised top-n selection against the per-bin heap scan it replaced (issue 21).

The oracle below is the numba scan of fourtex 0.2.0 (``fourtex/preprocess/freqsets.py``
``_select`` and ``fourtex/_kernels/heap.py`` before issue 21), kept verbatim but for
``cache=False``: a bounded min-heap per bin over the candidates in ascending ``|omega|``,
with an early exit. The new selection must give the same entries in the same order, bit
for bit, on every texture, including those full of exact ties.
"""

import math

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fourtex.core.levels import level_sizes
from fourtex.io.images import read_image
from fourtex.preprocess.freqsets import bin_footprint, bin_list, candidates, frequency_sets
from fourtex.preprocess.pyramid import band_limit, level_harshness
from fourtex.preprocess.spectrum import dft2
from helpers import SAMPLES


@numba.njit(inline="always")
def _better(sa, ia, sb, ib, ksq, kx, ky):
    if sa != sb:
        return sa > sb
    if ksq[ia] != ksq[ib]:
        return ksq[ia] < ksq[ib]
    if kx[ia] != kx[ib]:
        return kx[ia] < kx[ib]
    return ky[ia] < ky[ib]


@numba.njit
def _sift_up(hi, hs, j, ksq, kx, ky):
    while j > 0:
        p = (j - 1) // 2
        if _better(hs[p], hi[p], hs[j], hi[j], ksq, kx, ky):
            hi[p], hi[j] = hi[j], hi[p]
            hs[p], hs[j] = hs[j], hs[p]
            j = p
        else:
            break


@numba.njit
def _sift_down(hi, hs, n, ksq, kx, ky):
    j = 0
    while True:
        lch = 2 * j + 1
        if lch >= n:
            break
        worst = lch
        rch = lch + 1
        if rch < n and _better(hs[lch], hi[lch], hs[rch], hi[rch], ksq, kx, ky):
            worst = rch
        if _better(hs[j], hi[j], hs[worst], hi[worst], ksq, kx, ky):
            hi[j], hi[worst] = hi[worst], hi[j]
            hs[j], hs[worst] = hs[worst], hs[j]
            j = worst
        else:
            break


@numba.njit
def _heap_select(kx, ky, log_amp, fx, fy, suffix_max, limits, geom, cap, footprint, half_sigma2):
    nb = limits.shape[0]
    m = log_amp.shape[0]
    out = np.zeros((nb, cap), dtype=np.int64)
    count = np.zeros(nb, dtype=np.int64)
    ksq = kx * kx + ky * ky
    for r in range(nb):
        mx, my = limits[r, 0], limits[r, 1]
        theta, l1, l2 = geom[r, 0], geom[r, 1], geom[r, 2]
        a1 = half_sigma2 * l1 * l1
        a2 = half_sigma2 * l2 * l2
        c1, s1 = math.cos(theta), math.sin(theta)
        heap_i = np.empty(cap, dtype=np.int64)
        heap_s = np.empty(cap, dtype=np.float64)
        size = 0
        for i in range(m):
            wx = fx * kx[i]
            wy = fy * ky[i]
            if size == cap:
                w2 = wx * wx + wy * wy
                if suffix_max[i] - (a2 * w2 if footprint else 0.0) < heap_s[0]:
                    break
            if abs(kx[i]) <= mx and abs(ky[i]) <= my:
                continue
            s = log_amp[i]
            if footprint:
                p = c1 * wx + s1 * wy
                q = -s1 * wx + c1 * wy
                s -= a1 * p * p + a2 * q * q
            if size < cap:
                heap_i[size] = i
                heap_s[size] = s
                size += 1
                _sift_up(heap_i, heap_s, size - 1, ksq, kx, ky)
            elif s >= heap_s[0] and _better(s, i, heap_s[0], heap_i[0], ksq, kx, ky):
                heap_i[0] = i
                heap_s[0] = s
                _sift_down(heap_i, heap_s, size, ksq, kx, ky)
        count[r] = size
        n = size
        while n > 0:
            out[r, n - 1] = heap_i[0]
            n -= 1
            heap_i[0] = heap_i[n]
            heap_s[0] = heap_s[n]
            _sift_down(heap_i, heap_s, n, ksq, kx, ky)
    return out, count


def heap_sets(c, *, frequencies=64, angles=4, rank="footprint", harshness=0.8, fourier_from_level=1, sigma=0.5):
    """The oracle: ``(kx, ky, count)`` as fourtex 0.2.0's frequency_sets chose them."""
    w, h = c.width, c.height
    sizes = level_sizes(w, h)
    bins = bin_list(len(sizes), angles=angles, fourier_from_level=fourier_from_level)
    limits = np.zeros((len(bins), 2), np.int64)
    geom = np.zeros((len(bins), 3))
    for r, (a, level, sub) in enumerate(bins):
        cl = level_harshness(level, harshness=harshness, fourier_from_level=fourier_from_level)
        limits[r] = band_limit(sizes[level][0], cl), band_limit(sizes[level][1], cl)
        geom[r] = bin_footprint(a, level, sub, angles)
    cap = c.size if frequencies is None else min(frequencies, c.size)
    fx, fy = 2.0 * np.pi / w, 2.0 * np.pi / h
    order = np.argsort((fx * c.kx) ** 2 + (fy * c.ky) ** 2, kind="stable")
    with np.errstate(divide="ignore"):
        log_amp = np.log(c.amp[order])
    suffix_max = np.maximum.accumulate(log_amp[::-1])[::-1].copy()
    sel, count = _heap_select(c.kx[order], c.ky[order], log_amp, fx, fy, suffix_max, limits, geom, cap,
                              rank == "footprint", 0.5 * sigma * sigma)
    idx = order[sel]
    valid = np.arange(cap)[None, :] < count[:, None]
    return np.where(valid, c.kx[idx], 0), np.where(valid, c.ky[idx], 0), count


def assert_same_sets(t, **params):
    c = candidates(dft2(t), t.shape[1])
    new = frequency_sets(c, **params)
    kx, ky, count = heap_sets(c, **params)
    assert np.array_equal(new.count, count)
    assert np.array_equal(new.kx, kx) and np.array_equal(new.ky, ky)


def pink(rng, shape):
    """1/f-like noise: a photograph's statistics without ties."""
    return np.cumsum(np.cumsum(rng.random(shape) - 0.5, axis=0), axis=1)


@pytest.mark.parametrize("shape", [(64, 64, 3), (61, 127, 1), (1, 40, 1), (37, 1, 2), (96, 40, 4), (2, 2, 1)])
@pytest.mark.parametrize("params", [{}, {"rank": "magnitude"}, {"frequencies": 1}, {"frequencies": 7, "angles": 7},
                                    {"fourier_from_level": 0, "harshness": 0.5, "sigma": 2.0},
                                    {"fourier_from_level": 2, "sigma": 0.01}, {"frequencies": None}])
def test_selection_matches_the_heap_scan_on_noise(shape, params, rng):
    assert_same_sets(pink(rng, shape), **params)


@pytest.mark.parametrize("name", ["brick.png", "rock_383x191.png", "fence.png", "zoneplate.png", "text.png"])
@pytest.mark.parametrize("params", [{}, {"rank": "magnitude", "angles": 3, "frequencies": 16}])
def test_selection_matches_the_heap_scan_on_the_samples(name, params):
    assert_same_sets(read_image(SAMPLES / "textures" / name).pixels, **params)


def test_selection_matches_on_a_tiled_texture_with_a_sparse_spectrum(rng):
    # a texture tiled 4 x 4 has exact zeros off every fourth frequency: most candidates score -inf
    t = np.tile(pink(rng, (32, 32, 3)), (4, 4, 1))
    c = candidates(dft2(t), t.shape[1])
    assert np.count_nonzero(c.amp == 0) > c.size // 2
    for params in ({}, {"rank": "magnitude"}, {"frequencies": 500}):
        assert_same_sets(t, **params)


@pytest.mark.parametrize("kind", ["zeros", "constant", "checker", "stripes", "grid", "impulse"])
@pytest.mark.parametrize("params", [{}, {"rank": "magnitude"}, {"frequencies": 3, "angles": 2}, {"frequencies": None}])
def test_selection_matches_on_textures_full_of_ties(kind, params):
    h, w = 24, 32
    y, x = np.mgrid[0:h, 0:w]
    t = {"zeros": np.zeros((h, w)), "constant": np.full((h, w), 0.3), "checker": ((x + y) % 2).astype(float),
         "stripes": (x % 4 == 0) + 0.5 * (y % 4 == 0), "grid": ((x % 8 == 0) | (y % 6 == 0)).astype(float),
         "impulse": (x == 0) & (y == 0)}[kind].astype(float)
    assert_same_sets(t[:, :, None], **params)


@settings(max_examples=60, deadline=None)
@given(h=st.integers(1, 40), w=st.integers(1, 40), c=st.sampled_from([1, 3]), levels=st.integers(0, 3),
       frequencies=st.sampled_from([1, 2, 5, 16, 64, None]), angles=st.integers(1, 6),
       rank=st.sampled_from(["footprint", "magnitude"]), K=st.integers(0, 2), seed=st.integers(0, 2**16))
def test_property_ties_are_ordered_as_the_heap_ordered_them(h, w, c, levels, frequencies, angles, rank, K, seed):
    # few distinct texel values on a small grid: many frequencies of exactly equal amplitude
    rng = np.random.default_rng(seed)
    t = rng.integers(0, levels + 1, (h, w, 1)).astype(float) / max(levels, 1)
    t = np.repeat(t, c, axis=2)
    assert_same_sets(t, frequencies=frequencies, angles=angles, rank=rank, fourier_from_level=K)
