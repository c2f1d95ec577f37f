"""The b-buffers: level variances, level shares, mass conservation, the in-focus identity, occupancy, both orders."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.special import j1

import fourtex.preview.dof.bbuffer as bb
from fourtex.preview.dof.bbuffer import DISK_SIGMA, level_shares, level_variance, level_variances, recombine
from fourtex.preview.dof.layers import ABuffer


def _abuffer(W, H, pixel, rank, coc, color, coverage=None):
    """An A-buffer from explicit fragments (sorted by pixel, then rank)."""
    pixel = np.asarray(pixel, np.int64)
    order = np.lexsort((rank, pixel))
    pixel, rank = pixel[order], np.asarray(rank, np.int32)[order]
    F = pixel.shape[0]
    color = np.asarray(color, float).reshape(F, -1)[order]
    coc = np.asarray(coc, float)[order]
    cov = np.ones(F) if coverage is None else np.asarray(coverage, float)[order]
    offsets = np.zeros(W * H + 1, np.int64)
    offsets[1:] = np.cumsum(np.bincount(pixel, minlength=W * H))
    z = np.ones(F)
    return ABuffer(W, H, offsets, pixel, rank, np.zeros(F, np.int32), np.zeros(F, np.int8), z, cov,
                   np.zeros(F, np.int32), color, coc)


def _point_over(W, H, p, coc_point, value=1000.0, behind_coc=0.0):
    """A bright fragment at pixel p over a black layer that covers every pixel (rank 1 at p)."""
    N = W * H
    pixel = np.concatenate([np.arange(N), [p]])
    rank = np.zeros(N + 1, np.int32)
    rank[p] = 1
    rank[N] = 0
    coc = np.full(N + 1, behind_coc)
    coc[N] = coc_point
    color = np.zeros(N + 1)
    color[N] = value
    return _abuffer(W, H, pixel, rank, coc, color)


def test_disk_sigma_is_the_l2_closest_gaussian_to_the_disk_over_natural_images():
    # Minimise the transfer-function error against a disk of radius 1 over a 1/w^2 spectrum.
    w = np.linspace(1e-4, 60.0, 30001)
    hd = 2 * j1(w) / w
    sig = np.linspace(0.45, 0.7, 126)
    cost = [np.trapezoid((hd - np.exp(-0.5 * (s * w) ** 2)) ** 2 / w, w) for s in sig]
    assert sig[int(np.argmin(cost))] == pytest.approx(DISK_SIGMA, abs=0.002)
    # The disk's own variance (sigma = R / 2) is not the optimum.
    assert min(cost) < 0.8 * cost[int(np.argmin(abs(sig - 0.5)))]


def test_level_variances_grow_fourfold_and_extrapolate_exactly():
    v = level_variances(12)
    assert v[0] == 0.0
    ratios = v[2:] / v[1:-1]
    assert np.all((ratios > 3.9) & (ratios < 4.6))
    # Above the measured levels each level adds 4x the previous plus a constant: check the
    # extrapolation against a direct measurement of one level more.
    m = bb.MEASURED_LEVELS
    try:
        bb.MEASURED_LEVELS = m + 1
        level_variance.cache_clear()
        direct = level_variance(m + 1)
    finally:
        bb.MEASURED_LEVELS = m
        level_variance.cache_clear()
    assert level_variance(m + 1) == pytest.approx(direct, rel=1e-5)


@given(c=st.floats(0.0, 5000.0))
@settings(max_examples=200, deadline=None)
def test_level_shares_mix_to_the_matched_gaussians_variance(c):
    var = level_variances(10)
    lev, share = level_shares(np.array([c, -c]), var)
    assert lev[0] == lev[1] and share[0] == share[1]
    L, t = int(lev[0]), float(share[0])
    assert 0.0 <= t <= 1.0
    target = (0.5 * DISK_SIGMA * c) ** 2
    if target >= var[-1]:
        assert L == 9 and t == 0.0  # clamped at the coarsest level
    elif c < 1e-6:
        assert L == 0 and t == 0.0
    else:
        mix = (1 - t) * var[L] + t * var[L + 1]
        assert mix == pytest.approx(target, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("coc", [-0.7, -3.0, -9.5, -40.0, 2.5, 17.0])
@pytest.mark.parametrize("order", ["depth", "thesis"])
def test_a_blurred_point_conserves_mass_and_has_the_matched_gaussians_variance(coc, order):
    W = H = 128
    p = 64 * W + 61
    # A point in front of the focus over an in-focus black layer: nothing competes with
    # it, its mass is exact. Behind the focus the black layer must lie farther still, so
    # it is blurred more; where the two share a pyramid level they compete for occupancy
    # as if at one depth, which costs the point a little.
    ab = _point_over(W, H, p, coc, behind_coc=0.0 if coc < 0 else coc + 5.0)
    img, _ = recombine(ab, np.zeros(1), order=order)
    img = img.reshape(H, W)
    assert img.sum() == pytest.approx(1000.0, rel=1e-9 if coc < 0 else 0.02)
    y, x = np.mgrid[0:H, 0:W]
    m = img.sum()
    mx, my = (img * x).sum() / m, (img * y).sum() / m
    assert (mx, my) == pytest.approx((61.0, 64.0), abs=0.5)
    var = (img * ((x - mx) ** 2)).sum() / m
    assert var == pytest.approx((0.5 * DISK_SIGMA * coc) ** 2, rel=0.1, abs=0.05)


def test_in_focus_fragments_come_back_bit_for_bit(rng):
    W, H = 37, 23
    N = W * H
    color = rng.uniform(0, 5, (N, 3))
    coc = rng.uniform(-1e-7, 1e-7, N)  # rounding-sized: in focus
    img, _ = recombine(_abuffer(W, H, np.arange(N), np.zeros(N), coc, color), np.full(3, 9.0))
    np.testing.assert_array_equal(img, color)


def test_occupancy_front_to_back():
    # One pixel, three in-focus fragments: 0.6 red, 0.7 green, 1.0 blue. Front to back with
    # occupancy: red 0.6, green fills 0.4 of its 0.7 (scaled), blue gets nothing.
    W = H = 1
    ab = _abuffer(W, H, [0, 0, 0], [0, 1, 2], [0.0, 0.0, 0.0],
                  [[1, 0, 0], [0, 1, 0], [0, 0, 1]], coverage=[0.6, 0.7, 1.0])
    img, _ = recombine(ab, np.zeros(3))
    np.testing.assert_allclose(img[0], [0.6, 0.4, 0.0], atol=1e-15)
    # Too little coverage is normalised; nothing at all shows the background.
    img, _ = recombine(_abuffer(1, 1, [0], [0], [0.0], [[2.0, 2.0, 2.0]], coverage=[0.25]), np.zeros(3))
    np.testing.assert_allclose(img[0], [2.0, 2.0, 2.0])
    empty = _abuffer(2, 1, [0], [0], [0.0], [[1.0]])
    img, _ = recombine(empty, np.array([0.5]))
    assert img[1, 0] == 0.5


def test_the_two_orders_differ_where_a_deeper_layer_lies_in_front():
    # A 9 x 9 patch: A (rank 0, far in front, very blurred: faint) and behind it B (rank 1,
    # in front of the focus too, nearly sharp); around it a wall behind the focus, blurred
    # into the patch's rim. Strictly by depth B comes before the wall and fills the rim;
    # in the thesis's order B comes after all of layer 0, the wall included, and the wall
    # takes B's share of the rim.
    W = H = 33
    N = W * H
    y, x = np.divmod(np.arange(N), W)
    patch = (abs(x - 16) <= 4) & (abs(y - 16) <= 4)
    pixel = np.concatenate([np.arange(N), np.flatnonzero(patch)])
    rank = np.concatenate([np.zeros(N), np.ones(patch.sum())])
    coc = np.concatenate([np.where(patch, -40.0, 6.0), np.full(patch.sum(), -1.5)])
    color = np.concatenate([np.where(patch[:, None], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
                            np.tile([0.0, 1.0, 0.0], (patch.sum(), 1))])
    ab = _abuffer(W, H, pixel, rank, coc, color)
    depth, _ = recombine(ab, np.zeros(3), order="depth")
    thesis, _ = recombine(ab, np.zeros(3), order="thesis")
    rim = 16 * W + 12
    assert depth[rim, 1] > thesis[rim, 1] + 0.05
    assert depth[rim, 2] < thesis[rim, 2] - 0.05
    np.testing.assert_allclose(depth.sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(thesis.sum(axis=1), 1.0, atol=1e-12)
    with pytest.raises(ValueError, match="order"):
        recombine(ab, np.zeros(3), order="random")
