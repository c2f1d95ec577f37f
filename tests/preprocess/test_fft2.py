"""The two-pass inverse DFT is irfft2's bytes, for every shape, channel count and thread count."""

import numpy as np
import pytest
import scipy.fft
from hypothesis import example, given, settings
from hypothesis import strategies as st

from fourtex.preprocess.fft2 import irfft2_hwc


@settings(max_examples=120, deadline=None)
@given(st.integers(1, 70), st.integers(1, 70), st.integers(1, 4), st.sampled_from([1, 2]), st.booleans(),
       st.integers(0, 2**32 - 1))
@example(69, 67, 3, 1, False, 0)  # H W = 4623: 1.0 / 4623 in double is not pocketfft's factor
@example(67, 69, 1, 2, True, 1)
def test_bit_identical_to_irfft2(h, w, c, workers, overwrite, seed):
    rng = np.random.default_rng(seed)
    # A general half spectrum (not necessarily Hermitian along y), as the pyramids build them.
    g = rng.normal(size=(h, w // 2 + 1, c)) + 1j * rng.normal(size=(h, w // 2 + 1, c))
    want = scipy.fft.irfft2(g, s=(h, w), axes=(0, 1), workers=1)
    got = irfft2_hwc(g.copy() if overwrite else g, (h, w), workers=workers, overwrite=overwrite)
    assert got.dtype == np.float64 and got.shape == (h, w, c)
    assert np.array_equal(got, want)


@pytest.mark.parametrize("shape", [(1024, 1024, 3), (1023, 517, 4), (3, 1, 2)])
def test_inverts_rfft2_and_keeps_the_input_unless_allowed(shape):
    t = np.random.default_rng(5).random(shape)
    g = scipy.fft.rfft2(t, axes=(0, 1))
    before = g.copy()
    out = irfft2_hwc(g, shape[:2], workers=2)
    assert np.array_equal(g, before)  # overwrite=False leaves the caller's array alone
    assert np.max(np.abs(out - t)) < 1e-12
    assert np.array_equal(out, scipy.fft.irfft2(before, s=shape[:2], axes=(0, 1)))


@pytest.mark.parametrize("shape", [(1, 2731), (2, 2731), (69, 67), (3, 1541)])
def test_bit_identical_where_the_double_reciprocal_is_not_pocketffts(shape):
    # for these H W, 1.0 / (H W) in double differs from double(1 / (long double)(H W)), pocketfft's scale
    h, w = shape
    assert 1.0 / (h * w) != float(np.longdouble(1) / np.longdouble(h * w))
    g = np.random.default_rng(h).normal(size=(h, w // 2 + 1, 2)) + 0j
    assert np.array_equal(irfft2_hwc(g, shape), scipy.fft.irfft2(g, s=shape, axes=(0, 1)))
