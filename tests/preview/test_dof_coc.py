"""Thin-lens geometry: the circle of confusion against rays through the lens rim, the physical thin lens, lens
rays, the concentric map."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fourtex.preview.dof.coc import FOCUS_EPS, Lens, concentric_disk, thin_lens_coc
from fourtex.preview.geometry import Camera


def _camera(fov=40.0, size=(96, 64), shift=(0.0, 0.0)):
    return Camera.look_at((0.3, -0.2, 1.0), (1.0, 0.5, -4.0), (0.0, 1.0, 0.0), fov, size, shift)


@pytest.mark.parametrize("fov", [20.0, 60.0, 120.0])
@pytest.mark.parametrize("z", [0.4, 1.5, 3.999, 4.001, 9.0, 250.0])
def test_coc_is_the_spread_of_rays_through_the_lens_rim(fov, z):
    # A point at view depth z on the pinhole ray of some pixel; rays from rim points of
    # the lens through it reach the plane of focus at F(theta); the pixel that images
    # F(theta) (its pinhole projection) traces a circle whose diameter is the CoC.
    cam = _camera(fov)
    lens = Lens.for_camera(cam, 0.07, 4.0)
    X0, Y0 = 31.3, 17.8
    P = cam.position + z * cam.directions(X0, Y0)
    theta = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    L = lens.lens_point(np.cos(theta), np.sin(theta), cam)
    o = cam.position + L
    d = P - o
    F = o + d * (lens.focus_distance / (d @ cam.forward))[:, None]
    Xs, Ys, zf = cam.project(F)
    np.testing.assert_allclose(zf, lens.focus_distance, rtol=1e-12)
    centre = np.array([Xs.mean(), Ys.mean()])
    radii = np.hypot(Xs - centre[0], Ys - centre[1])
    assert np.ptp(radii) <= 1e-9 * max(1.0, radii.mean())  # a circle
    np.testing.assert_allclose(2 * radii.mean(), lens.coc(z), rtol=1e-9)
    np.testing.assert_allclose(centre, [X0, Y0], atol=1e-9)  # centred on the pinhole image


@given(f=st.floats(0.01, 0.2), zf_mult=st.floats(1.5, 100.0), z_mult=st.floats(1.01, 1000.0),
       a=st.floats(1e-4, 0.1), height=st.integers(16, 4096), sensor=st.floats(0.005, 0.05))
@settings(max_examples=60, deadline=None)
def test_coc_equals_the_physical_thin_lens_formula(f, zf_mult, z_mult, a, height, sensor):
    # 1/f = 1/u + 1/v: the sensor sits where the focus plane images, the point's image
    # at p; C = a |v - p| / p on the sensor, over the pixel pitch sensor / H.
    zf, z = f * zf_mult, f * z_mult
    v = 1.0 / (1.0 / f - 1.0 / zf)
    fov = 2 * math.degrees(math.atan(sensor / (2 * v)))
    cam = Camera.look_at((0, 0, 0), (0, 0, -1), (0, 1, 0), fov, (height, height))
    lens = Lens.for_camera(cam, a, zf)
    want = thin_lens_coc(z, aperture=a, focal_length=f, focus_distance=zf, sensor_height=sensor, height=height)
    np.testing.assert_allclose(lens.coc(z), want, rtol=1e-7, atol=1e-12)


def test_coc_formula_signs_and_limits():
    cam = _camera(45.0, (64, 48))
    lens = Lens.for_camera(cam, 0.1, 3.0)
    scale = 24 / math.tan(math.radians(22.5))
    assert lens.scale == pytest.approx(scale, rel=1e-12)
    assert lens.signed_coc(1.0) == pytest.approx(0.1 * (1 / 3 - 1) * scale)
    assert lens.signed_coc(1.0) < 0 < lens.signed_coc(10.0)
    assert lens.coc(3.0) < FOCUS_EPS
    assert lens.signed_coc(np.inf) == pytest.approx(lens.coc_infinity) == pytest.approx(0.1 / 3 * scale)
    for a, zf in ((0.0, 1.0), (-1.0, 1.0), (0.1, 0.0), (0.1, -2.0), (np.inf, 1.0)):
        with pytest.raises(ValueError):
            Lens.for_camera(cam, a, zf)


def test_lens_rays_meet_at_the_pixels_point_of_focus():
    cam = _camera(50.0, (40, 30), shift=(0.25, -0.5))
    lens = Lens.for_camera(cam, 0.3, 2.5)
    X = np.array([0.5, 20.0, 39.5])
    Y = np.array([0.5, 15.0, 29.5])
    F = cam.position + lens.focus_distance * cam.directions(X, Y)
    for u, v in ((0.0, 0.0), (1.0, 0.0), (-0.6, 0.8), (0.2, -0.3)):
        L = lens.lens_point(np.full(3, u), np.full(3, v), cam)
        o, d = lens.ray(cam, X, Y, L)
        np.testing.assert_allclose(d @ cam.forward, 1.0, atol=1e-14)  # ray parameter = view depth
        np.testing.assert_allclose(o + lens.focus_distance * d, F, atol=1e-12)
        np.testing.assert_allclose((o - cam.position) @ cam.forward, 0.0, atol=1e-15)  # on the lens plane
        assert np.all(np.linalg.norm(o - cam.position, axis=1) <= 0.15 + 1e-12)


def test_concentric_disk_is_area_preserving_and_fills_the_disk():
    n = 400
    g = (np.arange(n) + 0.5) / n
    u, v = np.meshgrid(g, g)
    x, y = concentric_disk(u, v)
    r = np.hypot(x, y)
    assert r.max() <= 1.0 + 1e-12
    for rho in (0.2, 0.5, 0.8, 0.95):
        assert np.mean(r < rho) == pytest.approx(rho * rho, abs=3e-3)
    ang = np.arctan2(y, x)
    for a0 in np.linspace(-np.pi, np.pi, 8, endpoint=False):
        frac = np.mean((ang >= a0) & (ang < a0 + np.pi / 4))
        assert frac == pytest.approx(1 / 8, abs=3e-3)
    x0, y0 = concentric_disk(0.5, 0.5)
    assert (x0, y0) == (0.0, 0.0)
    xc, yc = concentric_disk(1.0, 0.5)
    assert (xc, yc) == pytest.approx((1.0, 0.0))
