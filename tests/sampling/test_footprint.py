"""Footprint geometry (docs/design.md §6): closed-form SVD, LOD, sectors, validity, wrapping."""

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fourtex.sampling.footprint import MIN_AXIS, footprint, svd2, texel_coords, wrap_unit


def _rot(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s], [s, c]])


def _random_J(rng, n, lo=-3, hi=3):
    J = rng.normal(size=(n, 2, 2))
    return J * 10.0 ** rng.uniform(lo, hi, size=(n, 1, 1))


@pytest.mark.parametrize("scale_lo,scale_hi", [(-1, 1), (-12, -10), (10, 12), (-12, 12)])
def test_svd_matches_numpy(scale_lo, scale_hi):
    rng = np.random.default_rng(1)
    J = _random_J(rng, 2000, scale_lo, scale_hi)
    # Mixed-magnitude entries too: each entry scaled independently.
    J[:500] *= 10.0 ** rng.uniform(scale_lo, scale_hi, size=(500, 2, 2))
    fp = footprint(J, n_levels=10)
    U, S, _ = np.linalg.svd(J)
    np.testing.assert_allclose(fp.l1, np.maximum(S[:, 0], MIN_AXIS), rtol=1e-13)
    # LAPACK's small singular value is accurate to eps * l1 (absolute).
    assert np.all(np.abs(fp.l2 - np.maximum(S[:, 1], MIN_AXIS)) <= 1e-14 * S[:, 0] + 1e-300)
    sep = S[:, 1] < 0.9 * S[:, 0]
    dots = np.abs(np.sum(U[:, :, 0] * fp.e1, axis=1))
    np.testing.assert_allclose(dots[sep], 1.0, atol=1e-8)
    # J v1 = l1 e1, J v2 = l2 e2 (unclamped l2 = numpy's), unit & orthogonal vectors.
    r1 = np.einsum("nij,nj->ni", J, fp.v1) - fp.l1[:, None] * fp.e1
    r2 = np.einsum("nij,nj->ni", J, fp.v2) - S[:, 1:2] * fp.e2
    big = S[:, 0] > MIN_AXIS
    assert np.all(np.linalg.norm(r1, axis=1)[big] <= 1e-13 * S[big, 0])
    assert np.all(np.linalg.norm(r2, axis=1)[big] <= 1e-13 * S[big, 0])
    for v in (fp.e1, fp.e2, fp.v1, fp.v2):
        np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(np.sum(fp.e1 * fp.e2, axis=1), 0.0, atol=1e-14)
    np.testing.assert_allclose(np.sum(fp.v1 * fp.v2, axis=1), 0.0, atol=1e-14)


@pytest.mark.parametrize("seed", range(5))
def test_minor_axis_relative_accuracy(seed):
    # l2 = |det| / l1 exactly (det in rational arithmetic): relative accuracy even at
    # anisotropy 1e12, where l1 - l2 cancellation would lose everything.
    rng = np.random.default_rng(seed)
    M = _rot(rng.uniform(0, np.pi)) @ np.diag([1e6, 1e-6]) @ _rot(rng.uniform(0, np.pi)).T
    a, b, c, d = (float(x) for x in M.ravel())
    l1, l2, *_ = svd2(a, b, c, d)
    det = Fraction(a) * Fraction(d) - Fraction(b) * Fraction(c)
    exact_l2 = abs(float(det)) / l1
    assert l2 == pytest.approx(exact_l2, rel=1e-12)
    assert l1 == pytest.approx(1e6, rel=1e-12)


def test_zero_rank1_mirrored():
    J = np.array([
        np.zeros((2, 2)),
        [[2.0, 4.0], [3.0, 6.0]],        # exactly rank 1
        [[2.0, 0.0], [0.0, -1.0]],       # mirrored, det < 0
        [[0.0, 1e-300], [0.0, 0.0]],     # tiny
        [[1e300, 0.0], [0.0, 1e300]],    # huge
    ])
    fp = footprint(J, n_levels=5)
    assert fp.valid.all()
    assert fp.l1[0] == MIN_AXIS and fp.l2[0] == MIN_AXIS and fp.lod[0] == 0
    assert fp.l1[1] == pytest.approx(np.sqrt(65.0), rel=1e-15)
    assert fp.l2[1] == MIN_AXIS
    assert np.allclose(np.abs(fp.e1[1]), np.array([2.0, 3.0]) / np.sqrt(13.0))
    assert (fp.l1[2], fp.l2[2]) == (2.0, 1.0)
    np.testing.assert_allclose(J[2] @ fp.v2[2], 1.0 * fp.e2[2], atol=1e-15)
    assert fp.l1[3] == MIN_AXIS
    assert fp.l1[4] == 1e300 and fp.l2[4] == 1e300 and fp.lod[4] == 4
    for arr in (fp.e1, fp.e2, fp.v1, fp.v2, fp.theta):
        assert np.isfinite(arr).all()


def test_invalid_mask():
    J = np.tile(np.eye(2) * 3.0, (7, 1, 1))
    J[1, 0, 0] = np.nan
    J[2, 1, 1] = np.inf
    J[3, 0, 1] = -np.inf
    s = np.zeros(7)
    t = np.zeros(7)
    s[4] = np.nan
    t[5] = np.inf
    fp = footprint(J, n_levels=4, s=s, t=t)
    np.testing.assert_array_equal(fp.valid, [True, False, False, False, False, False, True])
    # Invalid rows carry the identity's footprint: finite, usable values.
    assert np.all(fp.l1[~fp.valid] == 1.0) and np.all(fp.l2[~fp.valid] == 1.0)
    for arr in (fp.l1, fp.l2, fp.e1, fp.v1, fp.theta, fp.lod, fp.sub):
        assert np.isfinite(arr).all()
    assert footprint(J, n_levels=4).valid.sum() == 4  # without s, t


@pytest.mark.parametrize("n_angles", [1, 2, 4, 8])
def test_sector_boundaries(n_angles):
    w = 180.0 / n_angles
    for k in range(n_angles):
        for delta, expect in ((-1e-7, k - 1), (1e-7, k), (0.0, k), (w / 2 - 1e-7, k)):
            ang = (k - 0.5) * w + delta  # boundary below sector k, plus delta
            ang_r = np.radians(ang)
            J = np.array([[[5.0 * np.cos(ang_r), 0.0], [5.0 * np.sin(ang_r), 0.0]]])
            fp = footprint(J, n_levels=4, n_angles=n_angles)
            assert 0.0 <= fp.theta[0] < 180.0
            assert fp.theta[0] == pytest.approx(ang % 180.0, abs=1e-9)
            assert fp.sector[0] == expect % n_angles, (ang, fp.theta[0])


def test_sector_centres_and_wrap():
    angles = np.array([0.0, 45.0, 90.0, 135.0, 179.999, 180.0 - 22.5, -1e-12, 22.5])
    r = np.radians(angles)
    J = np.zeros((len(r), 2, 2))
    J[:, 0, 0] = 2 * np.cos(r)
    J[:, 1, 0] = 2 * np.sin(r)
    fp = footprint(J, n_levels=3)
    np.testing.assert_array_equal(fp.sector, [0, 1, 2, 3, 0, 0, 0, 1])
    assert np.all((fp.theta >= 0) & (fp.theta < 180))


def test_lod_sub_and_anisotropy_clamp():
    rng = np.random.default_rng(3)
    J = _random_J(rng, 3000, -2, 4)
    fp = footprint(J, n_levels=7)
    np.testing.assert_allclose(fp.lod, np.clip(np.log2(fp.l1), 0, 6))
    np.testing.assert_allclose(fp.sub, np.clip(np.log2(fp.l2), 0, np.floor(fp.lod)))
    assert np.all(fp.sub <= fp.lod)
    fa = footprint(J, n_levels=7, max_anisotropy=4.0)
    np.testing.assert_array_equal(fa.l1, fp.l1)
    np.testing.assert_allclose(fa.l2, np.maximum(fp.l2, fp.l1 / 4.0))
    assert np.all(fa.anisotropy <= 4.0 * (1 + 1e-15))


def test_bad_arguments():
    with pytest.raises(ValueError, match="shape"):
        footprint(np.zeros((3, 2)), n_levels=2)
    with pytest.raises(ValueError, match="n_levels"):
        footprint(np.zeros((3, 2, 2)), n_levels=0)
    with pytest.raises(ValueError, match="n_angles"):
        footprint(np.zeros((3, 2, 2)), n_levels=2, n_angles=0)
    with pytest.raises(ValueError, match="max_anisotropy"):
        footprint(np.zeros((3, 2, 2)), n_levels=2, max_anisotropy=0.5)
    with pytest.raises(ValueError, match="s must"):
        footprint(np.zeros((3, 2, 2)), n_levels=2, s=np.zeros(2))
    assert len(footprint(np.zeros((0, 2, 2)), n_levels=3)) == 0


def test_wrap_exact_for_large_offsets():
    rng = np.random.default_rng(4)
    s = (rng.uniform(-5, 5, 1000) + 4e6) - 4e6  # so that s + 1e6, s - 3e6 are exact
    assert np.array_equal(wrap_unit(s + 1e6), wrap_unit(s))
    assert np.array_equal(wrap_unit(s - 3e6), wrap_unit(s))
    for W, H in [(1, 1), (7, 3), (256, 1)]:
        x, y = texel_coords(s + 1e6, -s, W, H)
        assert np.all((x >= 0) & (x < W) & (y >= 0) & (y < H))
        x0, _ = texel_coords(s, s, W, H)
        assert np.array_equal(x, x0)
    # Texel centres land on integers; -tiny wraps to just below W (or 0).
    x, y = texel_coords(np.array([0.5 / 8, 7.5 / 8, -1e-18]), np.array([0.5, 0.5, 0.5]), 8, 1)
    assert x[0] == 0 and x[1] == 7 and 0 <= x[2] < 8


_finite = st.floats(min_value=-1e12, max_value=1e12, allow_nan=False)
_special = st.sampled_from([0.0, 1e-12, -1e-12, 1e12, -1e12, 1.0, np.nan, np.inf, -np.inf])


@settings(max_examples=300, deadline=None)
@given(st.lists(st.one_of(_finite, _special), min_size=4, max_size=4))
def test_hypothesis_footprint_invariants(entries):
    J = np.array(entries, dtype=np.float64).reshape(1, 2, 2)
    fp = footprint(J, n_levels=9)
    assert fp.valid[0] == bool(np.isfinite(J).all())
    for arr in (fp.l1, fp.l2, fp.e1, fp.e2, fp.v1, fp.v2, fp.theta, fp.lod, fp.sub):
        assert np.isfinite(arr).all()
    assert fp.l1[0] >= fp.l2[0] >= MIN_AXIS
    assert 0 <= fp.theta[0] < 180 and 0 <= fp.sector[0] < 4
    assert 0 <= fp.sub[0] <= fp.lod[0] <= 8
    if fp.valid[0]:
        S = np.linalg.svd(J[0], compute_uv=False)
        assert fp.l1[0] == pytest.approx(max(S[0], MIN_AXIS), rel=1e-12)
        r1 = J[0] @ fp.v1[0] - S[0] * fp.e1[0]
        assert np.linalg.norm(r1) <= 1e-12 * S[0]
