"""Lat-long environment maps: blurred levels, conventions, lookups (fourtex.bump.envmap)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fourtex.bump.envmap import build_envmap, direction_to_latlong, latlong_directions, sample_env, texel_solid_angles


def _mean(level):
    h, w = level.shape[:2]
    a = texel_solid_angles(w, h)
    return np.einsum("h,hwc->c", a, level) / (4 * math.pi)


@pytest.mark.parametrize("shape", [(1, 1), (4, 8), (19, 37), (32, 64), (16, 16)])
@pytest.mark.parametrize("channels", [1, 3, 4])
def test_blurred_levels_conserve_the_mean(shape, channels, rng):
    img = rng.random(shape + (channels,)) ** 4 * 10  # high dynamic range
    env = build_envmap(img)
    m0 = _mean(img)
    for j in range(env.n_levels):
        np.testing.assert_allclose(_mean(env.level(j)), m0, rtol=1e-12)
    assert env.kappas[-1] == 0 and np.all(np.diff(env.kappas) < 0)


@settings(max_examples=15, deadline=None)
@given(h=st.integers(1, 12), w=st.integers(1, 24), seed=st.integers(0, 2**32 - 1))
def test_mean_conserved_property(h, w, seed):
    img = np.random.default_rng(seed).random((h, w, 2))
    env = build_envmap(img)
    for j in range(env.n_levels):
        np.testing.assert_allclose(_mean(env.level(j)), _mean(img), rtol=1e-11)


def test_solid_angles_sum_to_sphere():
    for w, h in [(1, 1), (8, 4), (37, 19), (256, 128)]:
        assert math.isclose(w * texel_solid_angles(w, h).sum(), 4 * math.pi, rel_tol=1e-13)


def test_constant_map_stays_nearly_constant():
    env = build_envmap(np.full((32, 64, 1), 2.5))
    for j in range(env.n_levels):
        lv = env.level(j)
        # The scatter conserves energy exactly; a constant is kept to the kernel's
        # discretisation (largest at the sharpest blurred level, near the poles).
        assert np.all(np.abs(lv - 2.5) < 2.5 * 0.03), j


def test_blur_matches_direct_vmf_convolution(rng):
    """Blurred texels against a brute-force gather of the normalised vMF kernel."""
    h, w = 32, 64
    img = rng.random((h, w, 1))
    env = build_envmap(img)
    dirs0 = latlong_directions(w, h).reshape(-1, 3)
    a0 = np.repeat(texel_solid_angles(w, h), w)
    for j in (2, 3, 4):
        lv = env.level(j)
        kappa = env.kappas[j]
        d = latlong_directions(lv.shape[1], lv.shape[0]).reshape(-1, 3)
        k = np.exp(kappa * (d @ dirs0.T - 1.0)) * a0[None, :]
        direct = (k @ img.reshape(-1, 1)) / k.sum(axis=1, keepdims=True)
        err = np.abs(lv.reshape(-1, 1) - direct)
        assert err.max() < 0.05 * img.max(), (j, err.max())
        assert err.mean() < 0.01, (j, err.mean())


def test_direction_roundtrip():
    w, h = 40, 20
    d = latlong_directions(w, h)
    x, y = direction_to_latlong(d.reshape(-1, 3), w, h)
    jj, ii = np.mgrid[0:h, 0:w]
    np.testing.assert_allclose(x, ii.ravel(), atol=1e-9)
    np.testing.assert_allclose(y, jj.ravel(), atol=1e-9)
    # Conventions: row 0 is the zenith, the centre column looks along -z.
    assert d[0, 0, 1] > 0.99
    np.testing.assert_allclose(direction_to_latlong(np.array([[0.0, 0.0, -1.0]]), w, h)[0], w / 2 - 0.5)


def test_sample_env_levels(rng):
    img = rng.random((16, 32, 3))
    env = build_envmap(img)
    d = latlong_directions(32, 16).reshape(-1, 3)
    np.testing.assert_allclose(sample_env(env, d, np.inf), img.reshape(-1, 3), atol=1e-12)
    np.testing.assert_allclose(sample_env(env, d, 0.0), np.broadcast_to(_mean(img), (d.shape[0], 3)), atol=1e-12)
    # Between two levels the lookup blends them linearly in log4(kappa).
    k = math.sqrt(env.kappas[2] * env.kappas[3])
    a, b = sample_env(env, d, env.kappas[2]), sample_env(env, d, env.kappas[3])
    np.testing.assert_allclose(sample_env(env, d, k), 0.5 * (a + b), atol=1e-12)


@pytest.mark.parametrize("bad", [np.nan, -1.0, np.inf])
def test_bad_environment(bad):
    img = np.ones((4, 8, 3))
    img[1, 2, 0] = bad
    with pytest.raises(ValueError):
        build_envmap(img)


def test_level_sizes_capped_by_the_blur_for_any_shape():
    import time

    from fourtex.bump.envmap import BLUR_TEXELS, build_envmap

    t0 = time.perf_counter()
    env = build_envmap(np.random.default_rng(0).random((1, 100000, 1)))
    assert time.perf_counter() - t0 < 60  # was quadratic: > 300 s
    for j in range(1, env.n_levels - 1):
        sigma = 1.0 / np.sqrt(env.kappas[j])
        assert env.widths[j] <= max(8, np.ceil(BLUR_TEXELS * 2 * np.pi / sigma))
    # A 2:1 map keeps W >> (j - 1) by H >> (j - 1): the cap never bites there.
    env = build_envmap(np.ones((32, 64, 1)))
    for j in range(1, env.n_levels - 1):
        assert (env.widths[j], env.heights[j]) == (max(8, 64 >> (j - 1)), max(4, 32 >> (j - 1)))
