"""The spline scheme's base: B-spline levels, responses, the LOD map and probes (docs/spline.md §1, §2)."""

import math

import numpy as np
import pytest
import scipy.ndimage as ndi
from hypothesis import given, settings
from hypothesis import strategies as st

from fourtex.core.levels import level_sizes
from fourtex.preprocess.spectrum import dft2
from fourtex.preprocess.spline import (
    band_image,
    inverse_lod_map,
    level_gammas,
    level_variances,
    lod_map,
    probe_config,
    probe_response,
    response_tables,
    spline_coefficients,
    spline_pyramid,
    spline_values,
)

SHAPES = [(32, 32), (24, 40), (15, 17), (1, 8), (7, 1), (1, 1)]


def gammas_for(h, w, g0=0.9, g=1.4):
    return level_gammas(len(level_sizes(w, h)), g0, g)


@pytest.mark.parametrize("shape", SHAPES)
def test_values_and_coefficients_convert_exactly(shape, rng):
    h, w = shape
    t = rng.random((h, w, 2))
    g = gammas_for(h, w)
    vals = spline_pyramid(dft2(t), w, g, values=True)
    coefs = spline_pyramid(dft2(t), w, g, values=False)
    for v, c in zip(vals, coefs, strict=True):
        assert np.max(np.abs(spline_coefficients(v) - c)) < 1e-13
        assert np.max(np.abs(spline_values(c) - v)) < 1e-13
        # scipy's periodic B-spline prefilter is an independent route to the same coefficients
        for ch in range(2):
            if min(v.shape[:2]) >= 2:
                ref = ndi.spline_filter(v[:, :, ch], order=3, mode="grid-wrap")
                assert np.max(np.abs(ref - c[:, :, ch])) < 1e-10


def test_constant_texture_gives_constant_levels():
    t = np.full((24, 40, 1), 0.3)
    for lv in spline_pyramid(dft2(t), 40, gammas_for(24, 40), values=True):
        assert np.max(np.abs(lv - 0.3)) < 1e-14


def test_levels_hold_each_frequency_with_its_response():
    """A single cosine, sampled finely from the spline: its own frequency carries R_L(k)."""
    h = w = 32
    y, x = np.mgrid[0:h, 0:w]
    g = gammas_for(h, w)
    rx, ry = response_tables(w, h, g)
    fine = 16  # the fine grid folds the spline's images at 2 pi fine m back: b(xi + 32 pi) < 1e-7
    for k in [(5, 3), (-7, 2), (1, 0), (0, 9), (14, -6)]:
        t = (0.3 * np.cos(2 * np.pi * (k[0] * x / w + k[1] * y / h) + 0.4) + 0.5)[:, :, None]
        coefs = spline_pyramid(dft2(t), w, g, values=False)
        for L in range(4):
            hl, wl = coefs[L].shape[:2]
            vv, uu = np.mgrid[0:h * fine, 0:w * fine] / fine
            xs = (uu + 0.5) * wl / w - 0.5
            ys = (vv + 0.5) * hl / h - 0.5
            b = ndi.map_coordinates(coefs[L][:, :, 0], [ys.ravel(), xs.ravel()], order=3, mode="grid-wrap",
                                    prefilter=False).reshape(h * fine, w * fine)
            F = np.fft.fft2(b) / b.size
            got = 2 * abs(F[k[1] % (h * fine), k[0] % (w * fine)]) / 0.3
            assert got == pytest.approx(rx[L, k[0] % w] * ry[L, k[1] % h], abs=5e-7)
            assert F[0, 0].real == pytest.approx(0.5, abs=1e-12)


def test_response_is_zero_outside_the_band_and_one_at_dc():
    rx, ry = response_tables(40, 24, gammas_for(24, 40))
    assert np.all(rx[:, 0] == 1.0) and np.all(ry[:, 0] == 1.0)
    for L, (wl, _hl) in enumerate(level_sizes(40, 24)):
        lim = math.ceil(wl / 2 - 1e-9) - 1
        k = np.arange(-20, 20)
        assert np.all(rx[L, k % 40][np.abs(k) > lim] == 0)
        assert np.all(rx[L, k % 40][np.abs(k) <= lim] > 0)


def test_band_image_is_the_sum_of_responses(rng):
    h, w = 16, 24
    t = rng.random((h, w, 1))
    F = np.fft.fft2(t[:, :, 0]) / (w * h)
    g = gammas_for(h, w)
    rx, ry = response_tables(w, h, g)
    coefs = spline_pyramid(dft2(t), w, g, values=False)
    ky, kx = np.mgrid[0:h, 0:w]
    for L in range(3):
        want = np.fft.ifft2(F * rx[L][kx] * ry[L][ky]).real * (w * h)
        got = band_image(coefs[L], (h, w))[:, :, 0]
        assert np.max(np.abs(got - want)) < 1e-13


@settings(deadline=None)
@given(st.floats(0.0, 12.0), st.sampled_from([0.0, 0.5, 1.0, 2.0]))
def test_lod_map_is_continuous_and_inverted(lod, shift):
    length = inverse_lod_map(lod, shift)
    assert lod_map(length, shift, 20.0) == pytest.approx(lod, abs=1e-9)
    eps = 1e-9
    assert abs(lod_map(length * (1 + eps), shift, 20.0) - lod_map(length, shift, 20.0)) < 1e-8


@settings(max_examples=300, deadline=None)
@given(st.floats(-6, 10), st.floats(0, 12), st.floats(0, math.pi), st.sampled_from([1, 2, 4, 6, 9]),
       st.floats(1.0, 16.0), st.floats(-3, 3))
def test_probes_are_normalised_symmetric_and_their_response_is_the_cosine_sum(lg1, aniso_lg, theta, probes,
                                                                               anisotropy, p):
    l1 = 2.0 ** lg1
    l2 = max(l1 / 2.0 ** aniso_lg, 1e-6)
    var = level_variances(64, 48, gammas_for(48, 64))
    coef, wts = np.zeros(probes), np.zeros(probes)
    ex, ey = math.cos(theta), math.sin(theta)
    L0, L1, f, count, spacing = probe_config(l1, l2, ex, ey, 0.5, var, anisotropy, probes, coef, wts)
    assert 1 <= count <= probes and 0 <= L0 <= L1 <= len(var) - 1 and 0.0 <= f < 1.0
    assert math.isclose(wts[:count].sum(), 1.0, rel_tol=1e-12) and np.all(wts[count:] == 0)
    assert np.allclose(wts[:count], wts[:count][::-1], rtol=1e-12, atol=0)
    t = (np.arange(count) - (count - 1) / 2) * spacing
    want = float(np.sum(wts[:count] * np.cos(t * p)))
    assert probe_response(coef, count, math.cos(0.5 * spacing * p)) == pytest.approx(want, abs=1e-12)
    if count > 1:  # the probes add what the base's blur lacks along the major axis
        vb = (1 - f) * (var[L0, 0] * ex * ex + var[L0, 1] * ey * ey) + f * (var[L1, 0] * ex * ex
                                                                           + var[L1, 1] * ey * ey)
        assert spacing <= 2.0 * math.sqrt(vb) * (1 + 1e-9) or count == probes
