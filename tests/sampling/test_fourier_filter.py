"""The Fourier filter against the analytic all-frequency ideal of docs/design.md §2."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from fourtex.preprocess.freqsets import candidates
from fourtex.preprocess.pipeline import preprocess_image
from fourtex.preprocess.spectrum import dft2
from fourtex.sampling.filters import sample
from fourtex.sampling.texture import Texture
from helpers import bandlimited_sum, cosine_texture


def analytic(t, s, tt, J, sigma=0.5):
    """The all-frequency ideal, built from numpy's FFT (independent of ``candidates()``)."""
    return bandlimited_sum(t, s, tt, J, sigma)


def random_footprints(rng, n, lo=-4, hi=6):
    J = rng.normal(0, 1, (n, 2, 2)) * np.exp2(rng.uniform(lo, hi, (n, 1, 1)))
    return rng.uniform(-5, 5, n), rng.uniform(-5, 5, n), J


@pytest.mark.parametrize("K", [0, 1])
@pytest.mark.parametrize("sigma", [0.5, 0.8])
def test_all_frequencies_equal_the_analytic_sum_in_memory(K, sigma, rng):
    t = rng.random((24, 40, 3))  # both sizes even: every Nyquist case, the corner included
    tex = Texture(t, bundle=preprocess_image(t, frequencies="all", fourier_from_level=K, sigma=sigma))
    s, tt, J = random_footprints(rng, 200)
    got = sample("fourier", tex, s, tt, J, sigma=sigma, band="exact")
    ref = analytic(t, s, tt, J, sigma)
    assert np.max(np.abs(got - ref)) <= 1e-12 * np.max(np.abs(ref))


@pytest.mark.parametrize("K", [0, 1])
def test_all_frequencies_from_a_bundle_equal_the_analytic_sum(tmp_path, K, rng):
    from click.testing import CliRunner

    from fourtex import load_bundle
    from fourtex.cli.main import main
    from fourtex.io.images import write_image

    t = rng.random((17, 30, 3))
    write_image(tmp_path / "t.exr", t)
    r = CliRunner().invoke(main, ["preprocess", str(tmp_path / "t.exr"), "-o", str(tmp_path / "o"), "-q",
                                  "--frequencies", "all", "--fourier-from-level", str(K)])
    assert r.exit_code == 0
    b = load_bundle(tmp_path / "o" / "t.ftex")
    src = b.levels[0] if K >= 1 else t.astype(np.float32).astype(np.float64)
    tex = Texture(src, bundle=b)
    s, tt, J = random_footprints(rng, 300)
    got = sample("fourier", tex, s, tt, J, band="exact")
    ref = analytic(t.astype(np.float32).astype(np.float64), s, tt, J)
    rel = np.sqrt(np.mean((got - ref) ** 2)) / np.sqrt(np.mean(ref ** 2))
    assert rel < 1e-6


def test_gpu_path_matches_ideal_at_texel_centres_with_zero_footprint(rng):
    # Zero footprint at level-0 texel centres: bilinear reads the texel, S_k = 1.
    t = rng.random((16, 20, 3))
    tex = Texture(t)
    y, x = np.mgrid[0:16, 0:20]
    s, tt = ((x + 0.5) / 20).ravel(), ((y + 0.5) / 16).ravel()
    got = sample("fourier", tex, s, tt, np.zeros((s.size, 2, 2)))
    np.testing.assert_allclose(got, t.reshape(-1, 3), atol=1e-12)


def test_more_terms_approach_the_ideal(rng):
    t = np.cumsum(np.cumsum(rng.random((64, 64, 1)) - 0.5, 0), 1)
    t = (t - t.min()) / (t.max() - t.min())
    tex = Texture(t)
    s, tt, _ = random_footprints(rng, 3000)
    # grazing footprints (anisotropy 8-64) at levels 3-5 along random directions: the
    # case the method is for, where the major-axis MIP level has lost what the minor
    # axis can still see
    ang = rng.uniform(0, np.pi, 3000)
    l1 = np.exp2(rng.uniform(3, 5, 3000))
    l2 = l1 / np.exp2(rng.uniform(3, 6, 3000))
    R = np.stack([np.stack([np.cos(ang), -np.sin(ang)], -1), np.stack([np.sin(ang), np.cos(ang)], -1)], -2)
    J = R @ (np.eye(2) * np.stack([l1, l2], -1)[:, None, :])
    ref = analytic(t, s, tt, J)
    errs = [np.sqrt(np.mean((sample("fourier", tex, s, tt, J, frequencies=n) - ref) ** 2)) for n in (0, 8, 64, 256)]
    assert errs[0] > errs[1] > errs[2] > errs[3]
    tri = np.sqrt(np.mean((sample("trilinear", tex, s, tt, J) - ref) ** 2))
    assert errs[2] < 0.5 * tri
    # What remains is the MIP part's: its band passes unsuppressed. Evaluating the band
    # exactly instead removes most of it.
    exact = np.sqrt(np.mean((sample("fourier", tex, s, tt, J, band="exact") - ref) ** 2))
    assert exact < 0.2 * errs[3]


def test_constant_texture_returns_the_constant(rng):
    tex = Texture(np.full((12, 9, 2), 0.3))
    s, tt, J = random_footprints(rng, 100)
    np.testing.assert_allclose(sample("fourier", tex, s, tt, J), 0.3, atol=1e-12)


def test_invalid_rows_are_zero_not_nan(rng):
    tex = Texture(rng.random((8, 8, 3)))
    J = np.zeros((4, 2, 2))
    J[0, 0, 0] = np.nan
    J[1, 1, 1] = np.inf
    out = sample("fourier", tex, np.array([0.1, 0.2, np.nan, 0.4]), np.zeros(4), J)
    assert np.all(np.isfinite(out))
    assert np.all(out[:3] == 0) and np.any(out[3] != 0)


def test_preprocess_options_and_errors(rng):
    tex = Texture(rng.random((16, 16, 1)))
    s, tt, J = random_footprints(rng, 10)
    a = sample("fourier", tex, s, tt, J, harshness=0.5, fourier_from_level=0, rank="magnitude", stored=16)
    assert a.shape == (10, 1) and np.all(np.isfinite(a))
    with pytest.raises(ValueError, match="unknown fourier option"):
        sample("fourier", tex, s, tt, J, bogus=1)
    with pytest.raises(ValueError, match="band"):
        sample("fourier", tex, s, tt, J, band="nope")


TEX = np.random.default_rng(7).random((32, 24, 3))
TEXTURE = Texture(TEX)
A_SUM = None


def _bound():
    c = candidates(dft2(TEX), 24)
    return np.abs(c.coef(np.arange(c.size))).sum(axis=0)


BOUND = _bound()
finite = st.floats(-1e7, 1e7, allow_nan=False)
entries = st.one_of(st.just(0.0), st.floats(-1e12, 1e12), st.sampled_from([1e-12, -1e-12, 1e12, 1e6]))


@settings(max_examples=60, deadline=None)
@given(s=finite, t=finite, j=hnp.arrays(np.float64, (2, 2), elements=entries))
def test_property_finite_and_bounded_and_wrapped(s, t, j):
    J = j[None]
    out = sample("fourier", TEXTURE, np.array([s]), np.array([t]), J)[0]
    assert np.all(np.isfinite(out))
    assert np.all(np.abs(out) <= BOUND + 1e-9)
    # s + 10^6 (and t + 10^6) gives the same value: phases come from wrapped coordinates
    if abs(s) < 1e6 and abs(t) < 1e6:
        moved = sample("fourier", TEXTURE, np.array([s + 1e6]), np.array([t - 1e6]), J)[0]
        # Representation errors of s + 1e6 and t - 1e6 (both coordinates move).
        wrap_err = (abs((s + 1e6) - 1e6 - s) + abs((t - 1e6) + 1e6 - t)) * 24 * 2 * np.pi * 12
        assert np.all(np.abs(moved - out) <= 1e-9 + BOUND * wrap_err)


#: float32 kernels (phases wrapped in float64 first) stay this close to float64, in units of
#: the bound |DC| + sum |a_k|: float32 round-off of a sum of up to 2 x 256 terms.
FLOAT32_BOUND = 2e-5


@settings(max_examples=40, deadline=None)
@given(s=st.floats(-1e6, 1e6), t=st.floats(-1e6, 1e6), j=hnp.arrays(np.float64, (2, 2), elements=st.floats(-64, 64)))
def test_property_float32_within_documented_bound(s, t, j):
    a = sample("fourier", TEXTURE, np.array([s]), np.array([t]), j[None])[0]
    b = sample("fourier", TEXTURE, np.array([s]), np.array([t]), j[None], precision="float32")[0]
    assert np.all(np.abs(a - b) <= FLOAT32_BOUND * BOUND.max())


@pytest.mark.parametrize("shape", [(24, 40), (17, 30), (16, 15), (9, 7)])
def test_all_frequencies_equal_the_numpy_sum_odd_and_even(shape, rng):
    h, w = shape
    t = rng.random((h, w, 2))
    tex = Texture(t, bundle=preprocess_image(t, frequencies="all", fourier_from_level=0))
    s, tt, J = random_footprints(rng, 150, lo=-6, hi=3)
    got = sample("fourier", tex, s, tt, J, band="exact")
    ref = analytic(t, s, tt, J)
    assert np.max(np.abs(got - ref)) <= 1e-12 * np.max(np.abs(ref))


#: Issue 9's reproduction: a cosine at (kx, ky) = (-32, 5) on a 64x64 texture, read between
#: texel centres (u = 3.5) with a footprint thin along u. The symmetric interpolant is
#: cos(pi u) cos(2 pi 5 v / 64 + 0.3) + 0.5, and cos(3.5 pi) = 0: the value is 0.5.
NYQ_X = np.arange(64.0)
NYQ_T = (np.cos(np.pi * NYQ_X[None, :] + 2 * np.pi * 5 * NYQ_X[:, None] / 64 + 0.3) + 0.5)[:, :, None]
NYQ_ARGS = (np.array([4 / 64]), np.array([7.5 / 64]), np.diag([0.01, 2.0])[None])


@pytest.mark.parametrize("K", [0, 1])
def test_nyquist_reproduction_gives_half(K):
    tex = Texture(NYQ_T, bundle=preprocess_image(NYQ_T, frequencies="all", fourier_from_level=K))
    got = sample("fourier", tex, *NYQ_ARGS, band="exact")
    assert abs(got[0, 0] - 0.5) < 1e-12
    assert abs(analytic(NYQ_T, *NYQ_ARGS)[0, 0] - 0.5) < 1e-12


def test_split_nyquist_terms_are_unchanged_at_texel_centres(rng):
    # Zero footprint at texel centres: the split halves add up to the texel, for even sizes.
    t = rng.random((8, 6, 1))
    tex = Texture(t, bundle=preprocess_image(t, frequencies="all", fourier_from_level=0))
    y, x = np.mgrid[0:8, 0:6]
    got = sample("fourier", tex, ((x + 0.5) / 6).ravel(), ((y + 0.5) / 8).ravel(), np.zeros((48, 2, 2)),
                 band="exact")
    np.testing.assert_allclose(got, t.reshape(-1, 1), atol=1e-12)


def test_split_nyquist_between_centres_is_cos_pi_u():
    # A pure Nyquist column pattern (-1)^u ky = 3: between centres the symmetric interpolant is
    # cos(pi u) cos(2 pi 3 v / H), so at u = x + 0.5 it vanishes; with zero footprint the
    # Fourier filter (every term, exact band) returns the mean.
    t = cosine_texture(8, 16, 8, 3, amp=0.25, phase=0.0, dc=0.5)
    tex = Texture(t, bundle=preprocess_image(t, frequencies="all", fourier_from_level=0))
    s = (np.arange(16) + 1.0) / 16  # u = x + 0.5
    got = sample("fourier", tex, s, np.full(16, 0.3), np.zeros((16, 2, 2)), band="exact")
    np.testing.assert_allclose(got, 0.5, atol=1e-12)
