"""The conventional box pyramid matches OpenImageIO's maketx, level by level."""

import numpy as np
import pytest

from fourtex.core.levels import level_sizes
from fourtex.preprocess.boxpyramid import box_pyramid, level_variances
from fourtex.sampling.oiio_peer import build_tx, read_tx_levels


@pytest.mark.parametrize("shape", [(16, 16, 3), (32, 8, 1), (13, 7, 3), (17, 23, 2), (1, 9, 1),
                                   (10, 12, 4), (5, 1, 1)])
def test_matches_maketx(shape, tmp_path):
    rng = np.random.default_rng(sum(shape))
    pixels = rng.random(shape).astype(np.float32).astype(np.float64)
    ours = box_pyramid(pixels)
    theirs = read_tx_levels(build_tx(pixels, cache_dir=tmp_path))
    assert len(ours) == len(theirs)
    for L, (a, b) in enumerate(zip(ours, theirs, strict=True)):
        assert a.shape == b.shape, L
        # maketx computes in float32 from float32 levels.
        np.testing.assert_allclose(a, b, rtol=0, atol=2e-6, err_msg=f"level {L}")


@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.uint8])
def test_even_levels_are_2x2_means(dtype):
    rng = np.random.default_rng(0)
    p = (rng.random((8, 16, 3)) * 200).astype(dtype)
    lv = box_pyramid(p)
    assert lv[0].dtype == np.float64 and np.array_equal(lv[0], p.astype(np.float64))
    q = p.astype(np.float64)
    np.testing.assert_allclose(lv[1], q.reshape(4, 2, 8, 2, 3).mean(axis=(1, 3)), rtol=1e-15)
    for L in range(len(lv)):  # the mean survives power-of-two box filtering
        assert lv[L].mean(axis=(0, 1)) == pytest.approx(q.mean(axis=(0, 1)), rel=1e-13)


def test_constant_and_2d_input():
    lv = box_pyramid(np.full((13, 5), 0.7))
    assert all(np.all(x == 0.7) for x in lv) and lv[-1].shape == (1, 1, 1)


def test_bad_input():
    with pytest.raises(ValueError):
        box_pyramid(np.zeros((0, 3, 1)))
    with pytest.raises(ValueError):
        box_pyramid(np.zeros(5))
    with pytest.raises(ValueError):
        level_sizes(0, 4)


def _measured_variance(W, H):
    """Per-texel variance of the pyramid's filter, from pyramids of x, x^2, y, y^2."""
    x = np.broadcast_to(np.arange(W, dtype=float)[None, :, None], (H, W, 1))
    y = np.broadcast_to(np.arange(H, dtype=float)[:, None, None], (H, W, 1))
    out = []
    for a in (x, y):
        m1, m2 = box_pyramid(a), box_pyramid(a * a)
        out.append([(q - p * p).mean() for p, q in zip(m1, m2, strict=True)])
    return np.array(out).T


@pytest.mark.parametrize("W,H", [(64, 32), (16, 1)])
def test_level_variances_power_of_two_exact(W, H):
    var = level_variances(W, H)
    np.testing.assert_allclose(var, _measured_variance(W, H), rtol=1e-12, atol=1e-12)
    L = np.arange(len(var))
    np.testing.assert_allclose(var[:5, 0], (4.0 ** L[:5] - 1) / 12)


def test_level_variances_odd_sizes():
    var = level_variances(53, 37)
    meas = _measured_variance(53, 37)
    np.testing.assert_allclose(var[:5], meas[:5], rtol=1e-2)
