"""The two ground truths (docs/ground-truths.md): the band-limited reference against the direct
all-frequency sum, its error bound, the Nyquist reproduction, and both references' convergence."""

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from fourtex.preview.pipeline import trace_scene
from fourtex.preview.scene import load_scene
from fourtex.sampling.filters import SampleCapWarning, sample
from fourtex.sampling.filters.reference_bandlimited import lattice_bound, sample_bandlimited
from fourtex.sampling.texture import Texture
from helpers import SAMPLES, bandlimited_sum, grid_bilinear


def footprints(rng, n, lo=-6, hi=4):
    J = rng.normal(0, 1, (n, 2, 2)) * np.exp2(rng.uniform(lo, hi, (n, 1, 1)))
    J[: n // 8, 1] = 0.3 * J[: n // 8, 0]  # rank-1 rows
    J[n // 8: n // 8 + 3] = 0.0  # zero footprints: the interpolant's point value
    return rng.uniform(-4, 4, n), rng.uniform(-4, 4, n), J


@pytest.mark.parametrize("shape", [(9, 7, 1), (16, 12, 2), (15, 16, 3), (1, 8, 1), (2, 2, 1), (6, 1, 1)])
@pytest.mark.parametrize("method", ["auto", "spectral", "lattice"])
def test_bandlimited_equals_the_direct_sum_odd_and_even(shape, method, rng):
    t = rng.random(shape)
    s, tt, J = footprints(rng, 160)
    stats = {}
    got = sample_bandlimited(Texture(t), s, tt, J, method=method, stats=stats)
    want = bandlimited_sum(t, s, tt, J)
    err = np.abs(got - want).max(axis=1)
    assert err.max() <= 1e-6
    assert np.all(err <= stats["error"] + 1e-13)  # the reported bound holds per pixel
    if method == "lattice" and shape[0] * shape[1] > 4:
        assert stats["lattice"] > 0  # the lattice route really ran


def test_bandlimited_through_the_reference_filter(rng):
    t = rng.random((10, 12, 3))
    s, tt, J = footprints(rng, 50)
    st_ = {}
    got = sample("reference", Texture(t), s, tt, J, reconstruction="bandlimited", tolerance=1e-9, stats=st_)
    assert np.abs(got - bandlimited_sum(t, s, tt, J)).max() <= 1e-9
    assert st_["unconverged"] == 0 and st_["max_error_estimate"] <= 1e-9
    with pytest.raises(ValueError, match="bilinear"):
        sample("reference", Texture(t), s, tt, J, reconstruction="bandlimited", density=2.0)
    with pytest.raises(ValueError, match="reconstruction"):
        sample("reference", Texture(t), s, tt, J, reconstruction="cubic")


TEX = np.random.default_rng(5).random((12, 10, 2))
TEXTURE = Texture(TEX)
entry = st.one_of(st.floats(-40, 40), st.just(0.0), st.floats(-1e-3, 1e-3))


@settings(max_examples=60, deadline=None)
@given(j=hnp.arrays(np.float64, (2, 2), elements=entry), s=st.floats(-1e3, 1e3), t=st.floats(-1e3, 1e3),
       sigma=st.sampled_from([0.3, 0.5, 1.0]), tol=st.sampled_from([1e-4, 1e-6, 1e-9]))
def test_property_error_bound_holds(j, s, t, sigma, tol):
    stats = {}
    got = sample_bandlimited(TEXTURE, np.array([s]), np.array([t]), j[None], sigma=sigma, tolerance=tol,
                             stats=stats)
    want = bandlimited_sum(TEX, np.array([s]), np.array([t]), j[None], sigma)
    assert stats["error"][0] <= tol * (1 + 1e-12)
    assert np.abs(got - want).max() <= stats["error"][0] + 1e-12


def test_lattice_bound_falls_with_the_factor_and_the_radius():
    sl2 = np.array([0.2, 0.5, 1.0, 4.0])
    for p in (1, 2, 4):
        assert np.all(np.diff(lattice_bound(sl2, p, 8.0)) <= 0)  # wider footprints alias less
    assert np.all(lattice_bound(sl2, 4, 8.0) <= lattice_bound(sl2, 2, 8.0))
    assert np.all(lattice_bound(sl2, 4, 9.0) <= lattice_bound(sl2, 4, 7.0))
    assert np.isinf(lattice_bound(np.array([1e-3]), 1, 8.0)[0])  # too thin a kernel: no bound


#: Issue 9's reproduction (tests/sampling/test_fourier_filter.py has the Fourier side).
NYQ_X = np.arange(64.0)
NYQ_T = (np.cos(np.pi * NYQ_X[None, :] + 2 * np.pi * 5 * NYQ_X[:, None] / 64 + 0.3) + 0.5)[:, :, None]


@pytest.mark.parametrize("reconstruction", ["bilinear", "bandlimited"])
def test_nyquist_reproduction_both_references_give_half(reconstruction):
    stats = {}
    got = sample("reference", Texture(NYQ_T), np.array([4 / 64]), np.array([7.5 / 64]), np.diag([0.01, 2.0])[None],
                 reconstruction=reconstruction, stats=stats)
    assert abs(got[0, 0] - 0.5) <= stats["error"][0] + 1e-12


def _scene_lookups(name, size=40, n=240):
    lk = trace_scene(load_scene(SAMPLES / "scenes" / f"{name}.toml", size=(size, size))).lookups[0]
    rows = np.linspace(0, len(lk) - 1, n).astype(int)
    return lk.texture, lk.s[rows], lk.t[rows], lk.J[rows]


@pytest.mark.parametrize("name", ["zoneplate", "slope"])
def test_bilinear_reference_doubling_changes_it_less_than_its_estimate(name):
    tex, s, t, J = _scene_lookups(name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SampleCapWarning)
        stats = {}
        base = sample("reference", tex, s, t, J, stats=stats)
        # Twice the density per axis, and the cap quadrupled so capped pixels get it too.
        fine = sample("reference", tex, s, t, J, density=2.0, max_samples=4 * 65536)
    change = np.abs(fine - base).max(axis=1)
    assert np.sqrt(np.mean(change ** 2)) < stats["rms_error_estimate"]
    conv = stats["error"] <= 1e-3
    assert conv.mean() > 0.9 and stats["unconverged"] == int((~conv).sum())
    assert change[conv].max() < 2e-3  # converged pixels move by at most twice the tolerance


def test_bilinear_reference_single_pass_is_the_old_grid(rng):
    tex = Texture(rng.random((16, 16, 1)))
    s, t, J = footprints(rng, 40, lo=-1, hi=3)
    from fourtex.sampling.filters.reference import sample_reference

    stats = {}
    one = sample("reference", tex, s, t, J, converge=False, stats=stats)
    np.testing.assert_array_equal(one, sample_reference(tex, s, t, J))
    assert np.all(np.isnan(stats["error"]))


def test_bandlimited_tighter_tolerance_changes_it_less_than_both_bounds():
    tex, s, t, J = _scene_lookups("zoneplate")
    a, b = {}, {}
    r1 = sample_bandlimited(tex, s, t, J, tolerance=1e-5, stats=a)
    r2 = sample_bandlimited(tex, s, t, J, tolerance=1e-9, stats=b)
    assert np.all(np.abs(r1 - r2).max(axis=1) <= a["error"] + b["error"])


# --- footprints wider than 1e15 texels: the bilinear reference's exact limit (issue 23 item 16)

def _line_average(img, s, t, p, q, across, n=200_000):
    """Independent limit: the bilinear reconstruction (scipy) averaged along the closed orbit of
    direction (p W, q H) through (s, t), under a Gaussian of ``across`` texels across it
    (30-point Gauss-Hermite), by dense sampling."""
    H, W, _ = img.shape
    u0, v0 = (s % 1) * W - 0.5, (t % 1) * H - 0.5
    E = np.array([p * W, q * H], float)
    L = np.hypot(*E)
    e = E / L
    w = np.array([-e[1], e[0]])
    a = (np.arange(n) + 0.5) / n * L
    z, wz = np.polynomial.hermite_e.hermegauss(30)
    tot = 0.0
    for zi, wi in zip(z, wz, strict=True):
        x = u0 + a * e[0] + zi * across * w[0]
        y = v0 + a * e[1] + zi * across * w[1]
        tot = tot + wi * grid_bilinear(img, (x + 0.5) / W, (y + 0.5) / H).mean(axis=0)
    return tot / wz.sum()


#: (texture shape, s, t, J, orbit (p, q), which part of J is the huge axis): a row (the issue's
#: case), a column with the screen axes turned, the diagonal of a square texture, and a (1, 2)
#: orbit of a 16x8 texture (its diagonal in texels).
LINE_CASES = {
    "row": ((8, 16, 2), 0.37, 2.75 / 8, [[1e17, 0.0], [0.0, 0.3]], (1, 0), "column 0"),
    "column": ((12, 10, 1), 0.61, 0.2, [[0.2, 0.1], [4e16, -3e16]], (0, 1), "row 1"),
    "diagonal": ((16, 16, 1), 0.3, 0.6, [[1e17, 0.0], [1e17, 0.1]], (1, 1), "column 0"),
    "one-two": ((8, 16, 3), 0.45, 0.15, [[1e20, 0.0], [1e20, 0.5]], (1, 2), "column 0"),
}


def _longer(J, part, k):
    J = np.array(J, float)
    if part == "column 0":
        J[:, 0] *= k
    else:
        J[1, :] *= k
    return J


@pytest.mark.parametrize("name", sorted(LINE_CASES))
def test_huge_footprint_is_the_average_along_its_line(name):
    # Before: the texture mean whenever the window exceeded 1e15 texels (0.303 off the row
    # average in the issue), with an error estimate of 0 and no unconverged pixels.
    shape, s, t, J, (p, q), part = LINE_CASES[name]
    J = np.array(J)
    rng = np.random.default_rng(len(name))
    H, W, C = shape
    # Noise plus a cosine constant along the orbit, at its crest through (s, t): the line's
    # average is far from the mean.
    y, x = np.mgrid[0:H, 0:W]
    u0, v0 = s * W - 0.5, t * H - 0.5
    wave = 0.4 * np.cos(2 * np.pi * (q * (x - u0) / W - p * (y - v0) / H))
    img = rng.random(shape) * 0.3 + wave[:, :, None]
    tex = Texture(img)
    sigma = 0.5
    # Across the line the Gaussian's std is sigma |J^T w|, w the orbit's unit normal in texels.
    e = np.array([p * W, q * H], float)
    w = np.array([-e[1], e[0]]) / np.hypot(*e)
    want = _line_average(img, s, t, p, q, sigma * np.hypot(*(J.T @ w)))
    mean = img.reshape(-1, C).mean(axis=0)
    assert np.abs(want - mean).min() > 0.1  # the mean (the old answer) is far off
    args = (tex, np.array([s]), np.array([t]), J[None])
    stats = {}
    got = sample("reference", *args, sigma=sigma, stats=stats)[0]
    assert np.abs(got - want).max() <= 2e-3  # within twice the default tolerance
    assert stats["error"][0] > 0 and stats["samples"] > 0
    assert stats["unconverged"] == int(stats["error"][0] > 1e-3)
    fine = sample("reference", *args, sigma=sigma, density=8.0, max_samples=1 << 20, converge=False)[0]
    assert np.abs(fine - want).max() <= 1e-4  # the grid converges to the independent limit
    # Past 1e15 the limit no longer depends on the length: 1e280 times longer gives the same value.
    far = sample("reference", tex, np.array([s]), np.array([t]), _longer(J, part, 1e280)[None], sigma=sigma)[0]
    np.testing.assert_allclose(far, got, rtol=0, atol=1e-12)
    # float32 lookups agree within the float32 bound.
    assert np.abs(sample("reference", *args, sigma=sigma, precision="float32")[0] - got).max() <= 2e-5


def test_huge_footprints_with_no_surviving_line_give_the_mean_exactly():
    rng = np.random.default_rng(4)
    img = rng.random((16, 12, 3))
    tex = Texture(img)
    mean = img.reshape(-1, 3).mean(axis=0)
    J = np.array([
        [[1e16, 3e15], [-2e15, 1e16]],          # both axes huge
        [[1e20, 0.0], [1e20 * (np.sqrt(2) - 1), 0.05]],  # a generic slope: no short closed orbit
        [[1e300, 1e300], [-1e300, 1e300]],
        [[1e17, 0.0], [0.0, 40.0]],             # along a row, but the minor axis spans many rows
    ])
    n = len(J)
    stats = {}
    got = sample("reference", tex, rng.random(n), rng.random(n), J, stats=stats)
    np.testing.assert_allclose(got, np.repeat(mean[None], n, 0), rtol=0, atol=1e-12)
    assert stats["unconverged"] == 0
