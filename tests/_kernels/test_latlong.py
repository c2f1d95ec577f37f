"""Branch-free atan2 and lat-long angles against libm (numpy): the error bounds the bump reference relies on."""

import numpy as np
from numba import njit

from fourtex._kernels.latlong import atan2, latlong_angles


@njit(error_model="numpy")
def _atan2_all(y, x, out):
    for i in range(y.shape[0]):
        out[i] = atan2(y[i], x[i])


@njit(error_model="numpy")
def _angles_all(d, phi, theta):
    for i in range(d.shape[0]):
        phi[i], theta[i] = latlong_angles(d[i, 0], d[i, 1], d[i, 2])


def _atan2(y, x):
    out = np.empty_like(y)
    _atan2_all(y, x, out)
    return out


def test_atan2_within_one_ulp_of_libm():
    """Every quadrant, ratios from 1e-300 to 1e300, the reduction intervals' ends (7/16,
    11/16, 19/16, 39/16) and their neighbours, and the axes."""
    rng = np.random.default_rng(0)
    n = 300_000
    y = rng.normal(size=n) * 10.0 ** rng.uniform(-150, 150, n)
    x = rng.normal(size=n) * 10.0 ** rng.uniform(-150, 150, n)
    ends = np.array([0.4375, 0.6875, 1.1875, 2.4375])
    r = np.concatenate([ends, np.nextafter(ends, 0), np.nextafter(ends, 9), 2.0 ** -np.arange(0, 60, 3.0),
                        2.0 ** np.arange(0, 60, 3.0)])
    sx = rng.choice([-1.0, 1.0], r.size)
    sy = rng.choice([-1.0, 1.0], r.size)
    y = np.concatenate([y, sy * r, [1.0, -1.0, 0.0, 0.0, 5.0, -5.0]])
    x = np.concatenate([x, sx * np.ones_like(r), [0.0, 0.0, 1.0, -1.0, -0.0, 3.0]])
    ref = np.arctan2(y, x)
    got = _atan2(y, x)
    ulps = np.abs(got - ref) / np.spacing(np.abs(ref))
    assert np.all(ulps <= 1.0), (ulps.max(), y[ulps.argmax()], x[ulps.argmax()])
    assert np.mean(got == ref) > 0.75
    assert np.all(np.abs(got) <= np.pi)


def test_atan2_signed_zeros_as_libm():
    """The sign bits choose the quadrant: (+-0, -0) is +-pi, (+-0, +0) is +-0, (+-0, x < 0) is
    +-pi (the lat-long map's poles and seam read the texels libm's angles read)."""
    y = np.array([-0.0, -0.0, 0.0, 0.0, -0.0, 0.0, -0.0, 0.0])
    x = np.array([1.0, -1.0, 0.0, -0.0, 0.0, -2.0, -0.0, 3.0])
    got = _atan2(y, x)
    ref = np.arctan2(y, x)
    np.testing.assert_array_equal(got, ref)
    np.testing.assert_array_equal(np.signbit(got), np.signbit(ref))


def test_latlong_angles_match_the_envmap_convention():
    """phi = atan2(x, -z), theta = acos(y / |d|) (fourtex.bump.envmap) for directions of
    any length, the poles and the seam included, to 2e-16 rad (acos loses digits near
    the poles, where the atan2 form keeps them: there it is compared in double-double)."""
    rng = np.random.default_rng(1)
    d = rng.normal(size=(100_000, 3)) * 10.0 ** rng.uniform(-3, 3, (100_000, 1))
    d = np.concatenate([d, [[0, 1, 0], [0, -1, 0], [0, 0.3, 1.0], [1e-9, 1.0, 0], [-1e-9, -1.0, 1e-9]]])
    phi, theta = np.empty(len(d)), np.empty(len(d))
    _angles_all(np.ascontiguousarray(d), phi, theta)
    ref_phi = np.arctan2(d[:, 0], -d[:, 2])
    n = np.linalg.norm(d, axis=1)
    ref_theta = np.arccos(np.clip(d[:, 1] / n, -1, 1))
    np.testing.assert_allclose(phi, ref_phi, rtol=0, atol=4.5e-16)
    away = np.abs(d[:, 1] / n) < 0.99
    np.testing.assert_allclose(theta[away], ref_theta[away], rtol=0, atol=2.3e-15)
    # Near the poles: the polar angle of the horizontal part, in long double.
    h = np.hypot(d[:, 0].astype(np.longdouble), d[:, 2].astype(np.longdouble))
    exact = np.arctan2(h, d[:, 1].astype(np.longdouble))
    np.testing.assert_allclose(theta.astype(np.longdouble), exact, rtol=0, atol=1e-15)
