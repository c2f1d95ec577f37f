"""The CPU samplers' own rules: point, bilinear, trilinear, EWA, reference (docs/design.md §7, §12).

What every filter promises (constant textures, invalid rows, float32, channels, hard
cases, option bounds) is tested for every registered filter in test_contract.py.
"""

import re
import warnings

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

from fourtex.preprocess.boxpyramid import level_variances
from fourtex.sampling.filters import FILTERS, SampleCapWarning, check_filter_name, filter_names, get_filter, sample
from fourtex.sampling.filters.bilinear import bilinear_lookup
from fourtex.sampling.filters.reference import reference_grid
from fourtex.sampling.texture import Texture
from helpers import grid_bilinear, random_footprints
from helpers import rotations as _rot

PRECISIONS = ["float64", "float32"]


# --- registry -------------------------------------------------------------------------

def test_registry():
    for name in ("point", "bilinear", "trilinear", "ewa", "fourier", "reference"):
        assert name in FILTERS and get_filter(name).name == name
    assert filter_names() == sorted(FILTERS)
    for bad in ("nope", None, 3):
        with pytest.raises(ValueError, match=r"unknown filter .* \(one of: " + re.escape(", ".join(filter_names()))):
            get_filter(bad)
        with pytest.raises(ValueError, match="unknown filter"):
            check_filter_name(bad)
    assert check_filter_name("gl-fourier") == "gl-fourier"  # lazy entries are names too
    tex = Texture(np.ones((4, 4, 1)))
    out = sample("trilinear", tex, np.zeros(2), np.zeros(2), np.zeros((2, 2, 2)))
    assert out.shape == (2, 1) and out.dtype == np.float64
    # The record is the filter: calling it is sample() without the name.
    assert np.array_equal(get_filter("trilinear")(tex, np.zeros(2), np.zeros(2), np.zeros((2, 2, 2))), out)


def test_reference_is_registered_once_by_design():
    # truth.py registers the converged reference; reference.py (the single pass) registers nothing,
    # so no import order decides which one 'reference' is.
    from fourtex.sampling.filters import truth

    assert FILTERS.get("reference") is truth.REFERENCE
    with pytest.raises(ValueError, match="already registered"):
        FILTERS.register("reference", truth.REFERENCE)


def test_lazy_filter_missing_module_fails_only_on_use():
    FILTERS.register_lazy("no-such-filter", "fourtex.sampling.filters.no_such_module:sample_x")
    try:
        assert "no-such-filter" in FILTERS and not FILTERS.is_loaded("no-such-filter")
        with pytest.raises(ValueError, match="unavailable"):
            get_filter("no-such-filter")
        assert sample("trilinear", Texture(np.ones((2, 2, 1))), np.zeros(1), np.zeros(1),
                      np.zeros((1, 2, 2))).shape == (1, 1)
    finally:
        FILTERS.unregister("no-such-filter")


# --- exact invariants -----------------------------------------------------------------

@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("shape", [(8, 8, 3), (5, 11, 1), (1, 6, 2)])
def test_bilinear_matches_scipy(precision, shape):
    rng = np.random.default_rng(6)
    img = rng.random(shape)
    s = rng.uniform(-50, 50, 500)
    t = rng.uniform(-50, 50, 500)
    ours = bilinear_lookup(img, s, t, precision=precision)
    theirs = grid_bilinear(img, s - np.floor(s), t - np.floor(t))
    np.testing.assert_allclose(ours, theirs, atol=1e-12 if precision == "float64" else 2e-5)
    # The 'bilinear' filter is level 0 whatever the footprint.
    J = np.tile(np.eye(2) * 100.0, (500, 1, 1))
    np.testing.assert_array_equal(sample("bilinear", Texture(img), s, t, J, precision=precision),
                                  ours)


def test_point_is_nearest_texel():
    img = np.arange(24.0).reshape(4, 6, 1)
    tex = Texture(img)
    x = np.array([0, 5, 3, 2])
    y = np.array([0, 3, 1, 2])
    s = (x + 0.49) / 6 + np.array([0, 3, -7, 1e6])
    t = (y + 0.51) / 4
    out = sample("point", tex, s, t, np.zeros((4, 2, 2)))
    np.testing.assert_array_equal(out[:, 0], img[y, x, 0])
    # mipmap=True reads level round(lod): J = 2 I gives lod 1, the 3x2 level.
    lv1 = tex.box_levels()[1]
    out = sample("point", tex, s, t, np.tile(np.eye(2) * 2.0, (4, 1, 1)), mipmap=True)
    iy = np.floor((t % 1) * 2).astype(int)
    ix = np.floor((s % 1) * 3).astype(int)
    np.testing.assert_array_equal(out[:, 0], lv1[iy, ix, 0])


@pytest.mark.parametrize("precision", PRECISIONS)
def test_trilinear_integer_and_fractional_lod(precision):
    rng = np.random.default_rng(7)
    tex = Texture(rng.random((32, 16, 3)))
    lv = tex.box_levels()
    s = rng.uniform(-3, 3, 200)
    t = rng.uniform(-3, 3, 200)
    tol = 1e-12 if precision == "float64" else 1e-5
    for L in range(len(lv)):
        J = _rot(rng.uniform(0, np.pi, 200)) * 2.0 ** L  # l1 = 2^L exactly: lod = L
        out = sample("trilinear", tex, s, t, J, precision=precision)
        np.testing.assert_allclose(out, grid_bilinear(lv[L], s % 1, t % 1), atol=tol)
    # lod = 1.25: 3/4 of level 1 + 1/4 of level 2; sigma scales the LOD by 2 sigma.
    J = np.tile(np.eye(2) * 2 ** 1.25, (200, 1, 1))
    want = 0.75 * grid_bilinear(lv[1], s % 1, t % 1) + 0.25 * grid_bilinear(lv[2], s % 1, t % 1)
    np.testing.assert_allclose(sample("trilinear", tex, s, t, J, precision=precision), want,
                               atol=tol)
    np.testing.assert_allclose(sample("trilinear", tex, s, t, J / 2, sigma=1.0,
                                      precision=precision), want, atol=tol)


def _ewa_level_sigma(scale, sigma, L, W, H):
    """Std (texels of level L, per axis) of EWA's tap Gaussian for isotropic J = scale I."""
    var = level_variances(W, H)[L]
    a = np.array([W / max(1, W >> L), H / max(1, H >> L)])
    return np.sqrt(((sigma * scale) ** 2 + (1 - a * a) / 6 - var) / (a * a))


@pytest.mark.parametrize("shape", [(64, 64, 3), (48, 32, 1)])
@pytest.mark.parametrize("L", [0, 1, 2, 3])
@pytest.mark.parametrize("precision", PRECISIONS)
def test_ewa_isotropic_matches_gaussian_filter(shape, L, precision):
    # With level_texels = 1.5 an isotropic footprint of l = 3 * 2^L texels (sigma 0.5)
    # has LOD exactly L and a tap Gaussian of >= 1 texel on level L, so EWA is the
    # level's discrete Gaussian filter, interpolated bilinearly at (s, t).
    rng = np.random.default_rng(8 + L)
    tex = Texture(rng.random(shape))
    H, W = shape[:2]
    lv = tex.box_levels()[L]
    scale = 1.5 * 2 ** L / 0.5
    sx, sy = _ewa_level_sigma(scale, 0.5, L, W, H)
    assert min(sx, sy) >= 1.0
    ref = gaussian_filter(lv, (sy, sx, 0), mode="wrap", truncate=5.0)
    n = 300
    s = rng.uniform(-20, 20, n)
    t = rng.uniform(-20, 20, n)
    J = np.tile(np.eye(2) * scale, (n, 1, 1))
    out = sample("ewa", tex, s, t, J, precision=precision, level_texels=1.5, radius=5.0)
    want = grid_bilinear(ref, s % 1, t % 1)
    rng_ = lv.max() - lv.min()
    assert np.abs(out - want).max() <= 0.01 * rng_  # the bound
    assert np.abs(out - want).max() <= 1e-4 * rng_  # what it actually achieves


def test_ewa_zero_footprint_is_bilinear():
    rng = np.random.default_rng(9)
    tex = Texture(rng.random((9, 14, 3)))
    s = rng.uniform(-5, 5, 300)
    t = rng.uniform(-5, 5, 300)
    for scale in (0.0, 1e-9, 1e-3):
        J = _rot(rng.uniform(0, np.pi, 300)) * scale
        out = sample("ewa", tex, s, t, J)
        np.testing.assert_allclose(out, grid_bilinear(tex.pixels, s % 1, t % 1), atol=1e-12)


@pytest.mark.parametrize("name", ["trilinear", "ewa"])
def test_beats_or_matches_quality_on_random_footprints(name):
    # Regression guard on accuracy against the brute-force reference (white noise,
    # the hardest texture): EWA must stay far better than trilinear.
    rng = np.random.default_rng(10)
    tex = Texture(rng.random((64, 64, 3)))
    s, t, J = random_footprints(rng, 300)
    ref = sample("reference", tex, s, t, J)
    tri = np.sqrt(np.mean((sample("trilinear", tex, s, t, J) - ref) ** 2))
    ewa = np.sqrt(np.mean((sample("ewa", tex, s, t, J) - ref) ** 2))
    assert ewa < 0.012  # measured 0.0055
    assert ewa < 0.35 * tri


def test_ewa_anisotropy_clamp_blurs_minor_axis():
    # A needle footprint (aniso 1e4) with clamp 16 equals the clamped footprint.
    rng = np.random.default_rng(11)
    tex = Texture(rng.random((32, 32, 1)))
    s = rng.random(50)
    t = rng.random(50)
    R = _rot(np.full(50, 0.3))
    needle = R @ np.diag([64.0, 64e-4])
    clamped = R @ np.diag([64.0, 4.0])
    a = sample("ewa", tex, s, t, needle, max_anisotropy=16)
    b = sample("ewa", tex, s, t, clamped, max_anisotropy=None)
    np.testing.assert_allclose(a, b, atol=1e-12)


# --- reference ------------------------------------------------------------------------

def test_reference_grid_spacing():
    J = np.array([[[40.0, 3.0], [1.0, 0.7]], [[0.01, 0.0], [0.0, 0.01]]])
    n1, n2, capped, c1, c2, v1, v2, ok = reference_grid(J, sigma=0.5)
    step1 = np.hypot(*c1.T) * 3.0 / (n1 - 1)   # window 6 sigma = 3 px
    step2 = np.hypot(*c2.T) * 3.0 / (n2 - 1)
    assert np.all(step1 <= 0.5 + 1e-12) and np.all(step2 <= 0.5 + 1e-12)
    assert np.all(n1 >= 8) and np.all(n2 >= 8) and not capped.any()
    assert n1[1] == 8 and n2[1] == 8


def test_reference_converges_on_grazing_footprint():
    rng = np.random.default_rng(12)
    tex = Texture(rng.random((32, 32, 3)))
    n = 40
    s = rng.random(n)
    t = rng.random(n)
    J = _rot(rng.uniform(0, np.pi, n)) @ np.diag([60.0, 0.8]) @ _rot(rng.uniform(0, np.pi, n))
    a = sample("reference", tex, s, t, J)
    b = sample("reference", tex, s, t, J, density=2.0)
    assert np.sqrt(np.mean((a - b) ** 2)) < 1e-3


def test_reference_cap_is_counted():
    tex = Texture(np.random.default_rng(13).random((8, 8, 1)))
    J = np.tile(np.diag([1e4, 1.0]), (5, 1, 1))
    J[0] = np.eye(2)
    stats = {}
    with pytest.warns(SampleCapWarning, match="4 of 5 pixels"):
        out = sample("reference", tex, np.zeros(5), np.zeros(5), J, max_samples=1024,
                     stats=stats)
    assert stats["capped"] == 4 and stats["pixels"] == 5
    assert stats["max_samples_per_pixel"] <= 1024
    assert np.isfinite(out).all()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sample("reference", tex, np.zeros(1), np.zeros(1), J[:1], stats=stats)
    assert stats["capped"] == 0


def test_reference_exact_rays():
    rng = np.random.default_rng(14)
    tex = Texture(rng.random((16, 16, 3)))
    W = H = 16
    n = 30
    s = rng.uniform(-2, 2, n)
    t = rng.uniform(-2, 2, n)
    J = _rot(rng.uniform(0, np.pi, n)) @ np.diag([6.0, 1.5])
    calls = []

    def affine(index, dX, dY):  # the affine map itself: exact mode must agree
        calls.append(len(index))
        du = J[index, 0, 0] * dX + J[index, 0, 1] * dY
        dv = J[index, 1, 0] * dX + J[index, 1, 1] * dY
        return s[index] + du / W, t[index] + dv / H

    affine_out = sample("reference", tex, s, t, J)
    exact_out = sample("reference", tex, s, t, J, exact=True, ray_uv=affine,
                       chunk_samples=5000)
    np.testing.assert_allclose(exact_out, affine_out, atol=1e-12)
    assert len(calls) > 1 and max(calls) <= 5000 + 10000  # chunked

    def half_miss(index, dX, dY):
        u, v = affine(index, dX, dY)
        return np.where(dX > 0, np.nan, u), v

    stats = {}
    out = sample("reference", tex, s, t, J, exact=True, ray_uv=half_miss, stats=stats)
    assert stats["misses"] > 0 and np.isfinite(out).all()
    lo, hi = tex.pixels.min(axis=(0, 1)), tex.pixels.max(axis=(0, 1))
    assert np.all((out >= lo - 1e-12) & (out <= hi + 1e-12))

    def all_miss(index, dX, dY):
        return np.full(len(index), np.nan), np.full(len(index), np.nan)

    out = sample("reference", tex, s, t, J, exact=True, ray_uv=all_miss)
    np.testing.assert_allclose(out, grid_bilinear(tex.pixels, s % 1, t % 1), atol=1e-12)
    with pytest.raises(ValueError, match="ray_uv"):
        sample("reference", tex, s, t, J, exact=True)
