"""OpenImageIO peers: maketx textures, TextureSystem lookups, and agreement with fourtex."""

import os

import numpy as np
import pytest

from fourtex.sampling.filters import sample
from fourtex.sampling.oiio_peer import OIIO_PEERS, build_tx, find_maketx, oiio_arguments, read_tx_levels, sample_oiio
from fourtex.sampling.texture import Texture


def test_find_maketx():
    assert os.access(find_maketx(), os.X_OK)


def test_build_tx_cache(tmp_path):
    rng = np.random.default_rng(0)
    p = rng.random((8, 8, 3))
    a = build_tx(p, cache_dir=tmp_path)
    mtime = a.stat().st_mtime_ns
    b = build_tx(Texture(p), cache_dir=tmp_path)  # same content via a Texture
    assert a == b and a.stat().st_mtime_ns == mtime
    c = build_tx(p + 1e-3, cache_dir=tmp_path)
    assert c != a
    assert sorted(x.name for x in tmp_path.iterdir()) == sorted([a.name, c.name])
    lv = read_tx_levels(a)
    assert [x.shape for x in lv] == [(8, 8, 3), (4, 4, 3), (2, 2, 3), (1, 1, 3)]
    np.testing.assert_allclose(lv[0], p, atol=1e-7)
    with pytest.raises(ValueError, match="NaN"):
        build_tx(np.full((2, 2, 1), np.nan), cache_dir=tmp_path)


def test_t_runs_down_the_image(tmp_path):
    # Distinct texels: OIIO returns pixels[y, x] at s = (x+.5)/W, t = (y+.5)/H.
    H, W = 4, 6
    img = np.arange(H * W, dtype=np.float64).reshape(H, W, 1)
    tx = build_tx(img, cache_dir=tmp_path)
    y, x = np.mgrid[0:H, 0:W]
    s = (x.ravel() + 0.5) / W
    t = (y.ravel() + 0.5) / H
    out = sample_oiio(tx, s, t, np.zeros((H * W, 2, 2)), mode="bilinear")
    np.testing.assert_array_equal(out[:, 0], img[y.ravel(), x.ravel(), 0])


@pytest.mark.parametrize("shape", [(16, 16, 3), (13, 7, 1), (5, 11, 4), (1, 9, 2)])
def test_bilinear_matches_oiio(shape, tmp_path):
    rng = np.random.default_rng(sum(shape))
    tex = Texture(rng.random(shape).astype(np.float32).astype(np.float64))
    n = 2000
    s = rng.uniform(-1e4, 1e4, n)
    t = rng.uniform(-3.0, 3.0, n)
    J = np.zeros((n, 2, 2))
    ours = sample("bilinear", tex, s, t, J)
    theirs = sample_oiio(build_tx(tex, cache_dir=tmp_path), s, t, J, mode="bilinear")
    assert np.abs(ours - theirs).max() <= 1e-3  # the bound
    assert np.abs(ours - theirs).max() <= 2e-5  # float32 coordinates in OIIO


def test_trilinear_matches_oiio_at_integer_lod(tmp_path):
    rng = np.random.default_rng(3)
    tex = Texture(rng.random((32, 32, 3)).astype(np.float32).astype(np.float64))
    tx = build_tx(tex, cache_dir=tmp_path)
    n = 500
    s = rng.uniform(-10, 10, n)
    t = rng.uniform(-10, 10, n)
    for L in range(6):
        # Axis-aligned isotropic J = 2^L I: both libraries read level L only.
        J = np.tile(np.eye(2) * 2.0 ** L, (n, 1, 1))
        ours = sample("trilinear", tex, s, t, J)
        theirs = sample_oiio(tx, s, t, J, mode="trilinear")
        assert np.abs(ours - theirs).max() <= 1e-3, L
        # Same through the registry-style peer (Texture in, maketx cached).
        peer = OIIO_PEERS["oiio-trilinear"](tex, s[:20], t[:20], J[:20], cache_dir=tmp_path)
        np.testing.assert_array_equal(peer, theirs[:20])


@pytest.mark.parametrize("mode", ["bilinear", "trilinear", "aniso"])
def test_modes_constant_invalid_rows_and_sigma(mode, tmp_path):
    rng = np.random.default_rng(4)
    tex = Texture(np.full((8, 4, 2), 0.25))
    tx = build_tx(tex, cache_dir=tmp_path)
    n = 50
    s = rng.uniform(-5, 5, n)
    t = rng.uniform(-5, 5, n)
    J = rng.normal(size=(n, 2, 2)) * 10.0 ** rng.uniform(-3, 3, (n, 1, 1))
    J[3, 0, 0] = np.nan
    s[7] = np.inf
    out = sample_oiio(tx, s, t, J, mode=mode, sigma=0.8)
    assert out.shape == (n, 2)
    ok = np.ones(n, bool)
    ok[[3, 7]] = False
    np.testing.assert_allclose(out[ok], 0.25, atol=1e-6)
    assert np.all(out[~ok] == 0)


def test_aniso_zero_footprint_is_bilinear(tmp_path):
    rng = np.random.default_rng(5)
    tex = Texture(rng.random((16, 16, 1)))
    tx = build_tx(tex, cache_dir=tmp_path)
    s = rng.random(300)
    t = rng.random(300)
    J = np.zeros((300, 2, 2))
    np.testing.assert_allclose(sample_oiio(tx, s, t, J, mode="aniso"),
                               sample_oiio(tx, s, t, J, mode="bilinear"), atol=1e-6)


def test_bad_arguments(tmp_path):
    tx = build_tx(np.ones((2, 2, 1)), cache_dir=tmp_path)
    z = np.zeros(2)
    with pytest.raises(ValueError, match="mode"):
        sample_oiio(tx, z, z, np.zeros((2, 2, 2)), mode="ewa")
    with pytest.raises(ValueError, match="sigma"):
        sample_oiio(tx, z, z, np.zeros((2, 2, 2)), sigma=-1)
    with pytest.raises(ValueError, match="J must"):
        sample_oiio(tx, z, z, np.zeros((3, 2, 2)))


def test_oiio_arguments_are_the_derivatives_in_st_units():
    # texture(s, t, dsdx, dtdx, dsdy, dtdy): J columns are d/dX and d/dY, rows u and v.
    J = np.array([[[1.0, 2.0], [3.0, 4.0]], [[np.nan, 0.0], [0.0, 1.0]]])
    s = np.array([1.25, 0.5])
    t = np.array([-0.25, 0.5])
    ok, (ss, tt, dsdx, dtdx, dsdy, dtdy) = oiio_arguments(s, t, J, 8, 16, sigma=1.0)
    assert ok.tolist() == [True, False]
    np.testing.assert_array_equal(ss, [0.25, 0.0])
    np.testing.assert_array_equal(tt, [0.75, 0.0])
    k = 2.0  # 2 sigma
    np.testing.assert_array_equal(dsdx, [k * 1 / 8, 0])
    np.testing.assert_array_equal(dsdy, [k * 2 / 8, 0])
    np.testing.assert_array_equal(dtdx, [k * 3 / 16, 0])
    np.testing.assert_array_equal(dtdy, [k * 4 / 16, 0])
