"""The two-pass inverse DFT is irfft2's bytes, for every shape, channel count and thread count."""

import numpy as np
import pytest
import scipy.fft
from hypothesis import given, settings
from hypothesis import strategies as st

from fourtex.preprocess.fft2 import irfft2_hwc


@settings(max_examples=120, deadline=None)
@given(st.integers(1, 70), st.integers(1, 70), st.integers(1, 4), st.sampled_from([1, 2]), st.booleans(),
       st.integers(0, 2**32 - 1))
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
