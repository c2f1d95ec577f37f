"""Vectorisable exp and sincos against libm (numpy): the error bounds the kernels rely on."""

import numpy as np
import pytest
from numba import njit

from fourtex._kernels.fastmath import EXP_NEG_MIN, exp_neg, sincos


@njit(error_model="numpy")
def _exp_all(x, out):
    for i in range(x.shape[0]):
        out[i] = exp_neg(x[i])


@njit(error_model="numpy")
def _sincos_all(x, s, c):
    for i in range(x.shape[0]):
        s[i], c[i] = sincos(x[i])


def _exp(x):
    out = np.empty_like(x)
    _exp_all(x, out)
    return out


def _sc(x):
    s, c = np.empty_like(x), np.empty_like(x)
    _sincos_all(x, s, c)
    return s, c


def test_exp_neg_within_one_ulp_of_libm():
    rng = np.random.default_rng(0)
    x = np.concatenate([-rng.exponential(2.0, 200_000), rng.uniform(EXP_NEG_MIN, 0, 200_000),
                        -np.logspace(-300, 2.85, 2000), [0.0, -0.0, -1e-300, EXP_NEG_MIN, -0.5 * np.log(2)]])
    ref = np.exp(x)
    got = _exp(x)
    ulps = np.abs(got - ref) / np.spacing(ref)
    assert ulps.max() <= 1.0
    assert _exp(np.array([0.0]))[0] == 1.0


def test_exp_neg_below_the_range_and_non_finite():
    x = np.array([-708.0001, -745.2, -1e300, -np.inf, np.nan])
    np.testing.assert_array_equal(_exp(x), 0.0)  # libm gives at most 3.3e-308 there (nan: documented 0)


@pytest.mark.parametrize("scale", [1.0, 30.0, 4.2e5, 2.0 ** 20])
def test_sincos_absolute_error(scale):
    # 4.2e5 ~ pi (W + H) for a 65536^2 texture: the largest phase the Fourier kernel forms.
    rng = np.random.default_rng(1)
    x = rng.uniform(-scale, scale, 200_000)
    x = np.concatenate([x, np.arange(-64, 65) * (np.pi / 4), [0.0, -0.0, 1e-300, scale, -scale]])
    s, c = _sc(x)
    assert np.abs(s - np.sin(x)).max() <= 2.3e-16
    assert np.abs(c - np.cos(x)).max() <= 2.3e-16
    # relative accuracy near zero (no cancellation in the reduction for small x)
    small = np.abs(x) < 0.5
    np.testing.assert_allclose(s[small], np.sin(x[small]), rtol=3e-16, atol=0)
