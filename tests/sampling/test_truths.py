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
from helpers import SAMPLES, bandlimited_sum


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
