"""Every filter at the extremes of its inputs: coordinates of 2^63 and 1e300, Jacobian entries at the float32 limit."""

import warnings

import numpy as np
import pytest

from fourtex.sampling.filters import FILTERS, SampleCapWarning, filter_names, sample
from fourtex.sampling.texture import Texture
from helpers import huge_column_case

TEX = Texture(np.random.default_rng(11).random((12, 10, 3)))
MEAN = TEX.pixels.reshape(-1, 3).mean(axis=0)
#: Every CPU filter (the GL filters of the optional extra, registered lazily, have their own
#: tests under tests/gpu), the reference also in its band-limited form.
CASES = [(name, {}) for name in filter_names() if FILTERS.is_loaded(name)] + [
    ("reference", {"reconstruction": "bandlimited"})]
PRECISIONS = ["float64", "float32"]
#: Filters whose widest footprint gives exactly the texture mean (harsh 1x1 level, DC term,
#: the reference's limit); the box pyramid's 1x1 level of an odd-sized texture is not the
#: exact mean (maketx-style resampling), so trilinear and EWA give their own top level.
MEAN_FILTERS = {"fourier", "reference"}
TOP_LEVEL_FILTERS = {"trilinear", "ewa"}
#: float32 kernels are within this of float64 for unit-range textures (README).
F32 = 2e-5


def run(name, opts, s, t, J, precision):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SampleCapWarning)
        return sample(name, TEX, np.asarray(s, float), np.asarray(t, float), np.asarray(J, float),
                      precision=precision, **opts)


def _ids(c):
    return c[0] + ("-" + "-".join(f"{v}" for v in c[1].values()) if c[1] else "")


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("case", CASES, ids=_ids)
@pytest.mark.parametrize("big", [2.0 ** 63, -(2.0 ** 63), 2.0 ** 64 + 2.0 ** 12, 1e300, -1e300])
def test_huge_integer_coordinates_wrap_to_zero(case, precision, big):
    # Every float64 this large is an integer: it wraps to s = 0 exactly (repeat mode).
    name, opts = case
    J = np.array([[[0.7, 0.2], [-0.1, 0.9]], [[3.0, 0.0], [0.0, 0.5]], [[0.0, 0.0], [0.0, 0.0]]])
    s0 = np.array([0.0, 0.0, 0.0])
    t0 = np.array([0.3, 0.55, 0.8])
    zero = np.zeros(3)
    tol = 1e-12 if precision == "float64" else F32
    for s, t, want in ((s0 + big, t0, (s0, t0)), (s0, zero + big, (s0, zero)), (s0 + big, zero + big, (s0, zero))):
        got = run(name, opts, s, t, J, precision)
        assert np.all(np.isfinite(got))
        np.testing.assert_allclose(got, run(name, opts, *want, J, precision), rtol=0, atol=tol)


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("case", CASES, ids=_ids)
@pytest.mark.parametrize("scale", [3.4e38, np.finfo(np.float32).max, 1e39, 1e300])
def test_jacobian_entries_at_the_float32_limit_and_beyond(case, precision, scale):
    name, opts = case
    J = scale * np.array([[[1.0, 0.5], [-0.25, 1.0]], [[1.0, 0.0], [0.0, 1.0]], [[0.0, 1.0], [1.0, 0.0]],
                          [[1.0, 1.0], [1.0, 1.0]]])
    s = np.array([0.1, 0.4, 0.6, 0.9])
    t = np.array([0.2, 0.5, 0.3, 0.7])
    got = run(name, opts, s, t, J, precision)
    assert np.all(np.isfinite(got))
    tol = 1e-6 if precision == "float64" else F32
    full = [0, 1, 2]  # full-rank rows; the last, rank-1 row averages along one line only
    if name in MEAN_FILTERS:
        np.testing.assert_allclose(got[full], np.repeat(MEAN[None], 3, 0), rtol=0, atol=tol)
    elif name in TOP_LEVEL_FILTERS:
        # Already at the 1x1 level for a footprint of 1e8 texels, far from any overflow.
        np.testing.assert_allclose(got, run(name, opts, s, t, J / scale * 1e8, precision), rtol=0, atol=tol)
    else:
        np.testing.assert_allclose(got, run(name, opts, s, t, np.zeros_like(J), precision), rtol=0, atol=1e-12)


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("column", [(1.0, 2.0), (1.0, 1.0), (1.0, 0.5)])
def test_fourier_huge_column_keeps_its_direction(column, precision):
    # A footprint 1e39 texels long along (1, 2) still passes the frequencies orthogonal to
    # it (kx = -2 ky on a square texture), so the value at 1e39 or 1e300 is the value at
    # 1e30 (past every level and every other S_k). Clipping each entry at the float32 limit
    # turned (1e39, 2e39) into (c, c) and passed (k, -k) instead: float32 off by 0.08.
    t, tex, s, tt, J = huge_column_case(column)

@pytest.mark.parametrize("precision", PRECISIONS)
def test_fourier_huge_entry_keeps_the_small_one_beside_it(precision):
    # J = [[0.3, 0.6], [big, 0]]: the first column is (0.3, big). Terms with omega_y = 0
    # see only 0.3 and 0.6 and pass; every other one is gone from big = 1e30 on. Scaling
    # the column by a power of two to keep big representable used to scale its 0.3 too
    # (float32 past 2e37, float64 past 1.1e307), so those terms were under-suppressed.
    t, tex, s, tt, _ = huge_column_case((1.0, 1.0))

    def J(big):
        return np.array([[[0.3, 0.6], [big, 0.0]]]).repeat(4, 0)

    want = sample("fourier", tex, s, tt, J(1e30))
    assert np.abs(want - t.mean()).max() > 1e-2  # the passing terms matter
    tol = 1e-12 if precision == "float64" else F32
    for big in (1e39, 1e300, 1e308, -1e308):
        np.testing.assert_allclose(sample("fourier", tex, s, tt, J(big), precision=precision), want,
                                   rtol=0, atol=tol, err_msg=f"big={big}")


    want = sample("fourier", tex, s, tt, J(1e30))
    assert np.abs(want - t.mean()).max() > 1e-2  # the orthogonal terms matter
    tol = 1e-12 if precision == "float64" else F32
    for big in (1e39, 1e300):
        np.testing.assert_allclose(sample("fourier", tex, s, tt, J(big), precision=precision), want, rtol=0, atol=tol)
