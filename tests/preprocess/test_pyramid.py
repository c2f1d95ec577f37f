import numpy as np
import pytest

from fourtex.core.levels import level_sizes
from fourtex.preprocess.pyramid import band_limit, band_mask, harsh_pyramid, level_spectrum_to_level0
from fourtex.preprocess.spectrum import dft2, full_spectrum, signed_freq
from helpers import cosine_texture


@pytest.mark.parametrize("n,c,expect", [(8, 0.8, 3), (8, 1.0, 3), (10, 0.8, 3), (10, 1.0, 4), (5, 1.0, 2),
                                        (1, 0.8, 0), (2, 0.5, 0), (128, 0.5, 31)])
def test_band_limit_is_strict(n, c, expect):
    assert band_limit(n, c) == expect
    assert expect < c * n / 2 <= expect + 1 + 1e-9


@pytest.mark.parametrize("shape", [(1, 1, 1), (1, 7, 1), (61, 127, 3), (384, 191, 1), (32, 32, 2)])
@pytest.mark.parametrize("harshness", [0.5, 0.8, 1.0])
@pytest.mark.parametrize("K", [0, 1])
def test_stored_levels_have_no_energy_outside_their_band(shape, harshness, K, rng):
    t = rng.random(shape)
    levels = harsh_pyramid(t, dft2(t), harshness=harshness, fourier_from_level=K)
    h, w = shape[:2]
    for L, lv in enumerate(levels):
        hl, wl = lv.shape[:2]
        assert (wl, hl) == level_sizes(w, h)[L]
        if L < K:
            continue
        f = np.fft.fft2(lv, axes=(0, 1))
        kx = signed_freq(wl)[None, :]
        ky = signed_freq(hl)[:, None]
        # Level-L frequency index k corresponds to the same level-0 frequency k.
        out = ~band_mask(kx, ky, (hl, wl), harshness)
        assert np.sum(np.abs(f[out]) ** 2) <= 1e-20 * max(1.0, np.sum(np.abs(f) ** 2))


@pytest.mark.parametrize("K", [0, 1])
def test_band_energy_plus_out_of_band_equals_original(K, rng):
    h, w = 61, 127
    t = rng.random((h, w, 3))
    full = full_spectrum(dft2(t), w)
    levels = harsh_pyramid(t, dft2(t), harshness=0.8, fourier_from_level=K)
    for L in range(max(K, 1), len(levels)):
        lv = levels[L]
        band = level_spectrum_to_level0(lv, (h, w))  # band part at full resolution
        e_band = np.sum(band ** 2)
        kx = signed_freq(w)[None, :]
        ky = signed_freq(h)[:, None]
        out = ~band_mask(kx, ky, lv.shape[:2], 0.8)
        e_out = np.sum(np.abs(full[out]) ** 2) / (w * h)
        assert e_band + e_out == pytest.approx(np.sum(t ** 2), rel=1e-12)


def test_level0_is_source_bit_for_bit_with_hybrid(rng):
    t = rng.random((33, 20, 3))
    levels = harsh_pyramid(t, dft2(t), harshness=0.5, fourier_from_level=1)
    assert np.array_equal(levels[0], t)


def test_constant_image_every_level_is_the_constant():
    t = np.full((37, 24, 2), 0.37)
    for lv in harsh_pyramid(t, dft2(t), harshness=0.8, fourier_from_level=0):
        np.testing.assert_allclose(lv, 0.37, atol=1e-14)


def test_decimation_samples_the_band_limited_texture_at_level_centres():
    # A cosine inside level 1's band is sampled exactly at u_i = (i + 0.5) W/W_1 - 0.5.
    h, w, kx, ky = 40, 64, 5, 3
    t = cosine_texture(h, w, kx, ky)
    lv = harsh_pyramid(t, dft2(t), harshness=0.8, fourier_from_level=1)[1]
    i = np.arange(32)
    j = np.arange(20)
    u = (i + 0.5) * 2 - 0.5
    v = (j + 0.5) * 2 - 0.5
    expect = 0.5 + 0.3 * np.cos(2 * np.pi * (kx * u[None, :] / w + ky * v[:, None] / h) + 0.4)
    np.testing.assert_allclose(lv[:, :, 0], expect, atol=1e-12)


def test_checkerboard_nyquist_energy_is_removed_from_every_level():
    t = ((np.indices((16, 16)).sum(0) % 2) * 1.0)[:, :, None]
    levels = harsh_pyramid(t, dft2(t), harshness=1.0, fourier_from_level=0)
    # All non-DC energy is at (8, 8), Nyquist of level 0, outside every band.
    for lv in levels:
        np.testing.assert_allclose(lv, 0.5, atol=1e-14)
