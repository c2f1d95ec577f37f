"""The ``fourier`` filter on spline-scheme data (docs/spline.md §4): invariants and independent cross-checks."""

import math

import numpy as np
import pytest
import scipy.ndimage as ndi
from hypothesis import example, given, settings
from hypothesis import strategies as st

from fourtex.preprocess.pipeline import preprocess_image
from fourtex.sampling.filters import sample
from fourtex.sampling.texture import Texture
from helpers import bandlimited_sum, spline_filter_reference


def random_footprints(rng, n, lo=-4, hi=6):
    J = rng.normal(0, 1, (n, 2, 2)) * np.exp2(rng.uniform(lo, hi, (n, 1, 1)))
    return rng.uniform(-5, 5, n), rng.uniform(-5, 5, n), J


def spline_texture(pixels, **params):
    params.setdefault("scheme", "spline")
    return Texture(pixels, bundle=preprocess_image(pixels, **params))


@pytest.mark.parametrize("shape", [(24, 40, 3), (17, 9, 1), (16, 16, 4)])
@pytest.mark.parametrize("probes", [1, 6])
def test_matches_an_independent_numpy_implementation(shape, probes, rng):
    t = rng.random(shape)
    tex = spline_texture(t, probes=probes, terms=40)
    s, tt, J = random_footprints(rng, 150)
    got = sample("fourier", tex, s, tt, J)
    ref = spline_filter_reference(tex.bundle, s, tt, J)
    assert np.max(np.abs(got - ref)) < 1e-10


@pytest.mark.parametrize("sigma", [0.5, 0.9])
def test_every_frequency_and_the_exact_base_give_the_bandlimited_truth(sigma, rng):
    t = rng.random((24, 40, 3))  # both sizes even: every Nyquist case, the corner included
    tex = spline_texture(t, terms="all", budget="all", sigma=sigma)
    s, tt, J = random_footprints(rng, 200)
    got = sample("fourier", tex, s, tt, J, sigma=sigma, band="exact")
    ref = bandlimited_sum(t, s, tt, J, sigma)
    assert np.max(np.abs(got - ref)) <= 1e-9 * np.max(np.abs(ref))


def test_constant_texture_gives_the_constant(rng):
    t = np.full((20, 12, 3), 0.37)
    tex = spline_texture(t)
    s, tt, J = random_footprints(rng, 300, lo=-8, hi=12)
    for precision, tol in (("float64", 1e-12), ("float32", 2e-6)):
        got = sample("fourier", tex, s, tt, J, precision=precision)
        assert np.max(np.abs(got - 0.37)) < tol


def test_tiny_footprint_without_terms_is_the_level0_spline(rng):
    t = rng.random((16, 24, 2))
    tex = spline_texture(t)
    n = 100
    s, tt = rng.uniform(-3, 3, n), rng.uniform(-3, 3, n)
    J = np.zeros((n, 2, 2))
    got = sample("fourier", tex, s, tt, J, frequencies=0)
    lv = tex.bundle.levels[0]
    u, v = np.mod(s * 24 - 0.5, 24), np.mod(tt * 16 - 0.5, 16)
    for c in range(2):
        coef = ndi.spline_filter(lv[:, :, c], order=3, mode="grid-wrap")
        want = ndi.map_coordinates(coef, [v, u], order=3, mode="grid-wrap", prefilter=False)
        assert np.max(np.abs(got[:, c] - want)) < 1e-12


def test_float32_stays_close_to_float64(rng):
    t = rng.random((32, 32, 3))
    tex = spline_texture(t)
    s, tt, J = random_footprints(rng, 2000)
    a = sample("fourier", tex, s, tt, J)
    b = sample("fourier", tex, s, tt, J, precision="float32")
    assert np.max(np.abs(a - b)) < 2e-5


def test_invalid_rows_are_zero_and_coordinates_wrap(rng):
    t = rng.random((16, 16, 3))
    tex = spline_texture(t)
    s, tt, J = random_footprints(rng, 64)
    base = sample("fourier", tex, s, tt, J)
    shifted = sample("fourier", tex, s + 1e6, tt - 3e5, J)
    assert np.max(np.abs(base - shifted)) < 1e-9
    s2, J2 = s.copy(), J.copy()
    s2[::3] = np.nan
    J2[1::3, 0, 0] = np.inf
    got = sample("fourier", tex, s2, tt, J2)
    bad = np.zeros(64, bool)
    bad[::3] = bad[1::3] = True
    assert np.all(got[bad] == 0)
    assert np.array_equal(got[~bad], base[~bad])


@pytest.mark.parametrize("big", [1e12, 3.4e38, 1e300])
def test_huge_footprints_give_the_mean(big, rng):
    t = rng.random((16, 20, 3))
    tex = spline_texture(t)
    J = np.tile(np.diag([big, big]), (8, 1, 1))
    for precision in ("float64", "float32"):
        got = sample("fourier", tex, rng.uniform(0, 1, 8), rng.uniform(0, 1, 8), J, precision=precision)
        assert np.all(np.isfinite(got))
        assert np.max(np.abs(got - t.mean(axis=(0, 1)))) < 1e-6


_TEX = np.random.default_rng(11).random((12, 20, 3))
_DATA = preprocess_image(_TEX, scheme="spline", terms=24)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(-1e6, 1e6), st.floats(-1e6, 1e6),
                          st.sampled_from(["generic", "rank1", "zero", "mirrored", "aniso", "huge", "tiny"]),
                          st.floats(-3.0, 3.0), st.floats(0.0, math.pi), st.floats(-12.0, 12.0)),
                min_size=1, max_size=6))
# Found by CI: far from the origin the two implementations' rounding differs by ~1e-9.
@example([(838861.2582430667, -1.25, "generic", 0.0, 0.0, 1.0)])
def test_property_hard_footprints_match_the_independent_implementation(cases):
    s = np.array([c[0] for c in cases])
    t = np.array([c[1] for c in cases])
    J = []
    for _, _, kind, lg, ang, lg2 in cases:
        c, sn = math.cos(ang), math.sin(ang)
        R = np.array([[c, -sn], [sn, c]])
        a, b = 2.0 ** lg, 2.0 ** (lg - abs(lg2) / 2)
        M = {"generic": R @ np.diag([a, b]), "rank1": R @ np.diag([a, 0.0]), "zero": np.zeros((2, 2)),
             "mirrored": R @ np.diag([a, -b]), "aniso": R @ np.diag([a, a * 1e-6]),
             "huge": R @ np.diag([1e12, 1e3]), "tiny": R @ np.diag([1e-9, 1e-12])}[kind]
        J.append(M)
    J = np.array(J)
    tex = Texture(_TEX, bundle=_DATA)
    got = sample("fourier", tex, s, t, J)
    assert np.all(np.isfinite(got))
    ref = spline_filter_reference(_DATA, s, t, J)
    # An isotropic footprint has no major axis: its sector and the probes' direction are whatever
    # the SVD returns, and two SVDs may differ (the filter's choice is deterministic, not unique).
    sv = np.linalg.svd(J, compute_uv=False)
    defined = (sv[:, 0] == 0) | (sv[:, 0] > sv[:, 1] * (1 + 1e-6))
    # A lookup's texel position u = s·W carries eps·|u| of rounding, and the two implementations
    # wrap and scale in different orders, so far from the origin they sample points that many
    # texels apart. The filtered texture's slope is below 4 per texel here (data in [0, 1], spline
    # coefficients at most 3x the data; 0.73 measured by finite differences), so the
    # bound grows with the coordinates: 1e-9 near the origin, ~5e-8 at s = 1e6 on 20 texels.
    h, w = _TEX.shape[:2]
    eps = np.finfo(np.float64).eps
    tol = 1e-9 + 4 * 4 * eps * (np.abs(s) * w + np.abs(t) * h)
    err = np.max(np.abs(got - ref), axis=1)
    assert np.all((err < tol)[defined]), (err[defined], tol[defined])
