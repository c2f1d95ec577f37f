"""The converged shade-averaging reference (fourtex.bump.reference)."""

import numpy as np
import pytest

import fourtex.bump.shading as S
from fourtex.bump.normalmap import load_normal_map
from fourtex.bump.reference import REFINE_FACTOR, capped_pixels, converged_reference
from fourtex.preview.scene import load_scene
from fourtex.preview.stages.lighting import scene_shading
from helpers import ROOT

SCENES = ROOT / "samples" / "scenes"
#: Radians per pixel of the sample bump scenes' camera (50 degrees over 256 pixels): the
#: pixel ray's own spread blurs the sun's reflection as in a render.
PIXEL_ANGLE = 0.00364


def _setup(n=24, seed=3, scale=(3.0, 6.0)):
    """The reeded map under the sky, n pixels of a plate facing the camera at 45 degrees,
    footprints of ``scale`` texels (sheared, random): the sun streaks across some."""
    sc = load_scene(SCENES / "bump_reeded.toml")
    model = scene_shading(sc)
    nm = load_normal_map(ROOT / "samples" / "normals" / "reeded_normal.png")
    rng = np.random.default_rng(seed)
    s, t = rng.random(n), rng.random(n)
    J = np.empty((n, 2, 2))
    for i in range(n):
        a = rng.uniform(*scale)
        th = rng.uniform(0, np.pi)
        c, sn = np.cos(th), np.sin(th)
        J[i] = np.array([[c, -sn], [sn, c]]) @ np.diag([a, a * rng.uniform(0.3, 1.0)])
    V = np.tile([0.0, np.sqrt(0.5), np.sqrt(0.5)], (n, 1)) + rng.normal(scale=0.05, size=(n, 3))
    V /= np.linalg.norm(V, axis=1, keepdims=True)
    frames = (np.tile([1.0, 0, 0], (n, 1)), np.tile([0, 0, -1.0], (n, 1)), np.tile([0, 1.0, 0], (n, 1)), V)
    return nm, model, s, t, J, frames


def test_halving_the_spacing_changes_it_less_than_its_estimate():
    """One more halving of every pixel's finest spacing moves the
    converged reference by less than its reported RMS error estimate; converged pixels
    move by less than twice the tolerance."""
    nm, model, s, t, J, frames = _setup()
    tol = 2e-2
    out, rep = converged_reference(nm, model, s, t, J, frames, tolerance=tol, max_samples=1 << 20,
                                   pixel_angle=PIXEL_ANGLE)
    assert rep.passes >= 2 and not rep.capped.any()
    finer = np.empty_like(out)
    for h in np.unique(rep.spacing):
        m = np.flatnonzero(rep.spacing == h)
        finer[m] = S.shade_bump(nm, "reference", model, s[m], t[m], J[m], tuple(f[m] for f in frames),
                                reference_spacing=h / 2, max_samples=1 << 22, pixel_angle=PIXEL_ANGLE)
    change = np.max(np.abs(finer - out), axis=1)
    assert np.sqrt(np.mean(change ** 2)) < np.sqrt(np.mean(rep.error ** 2)), (change, rep.error)
    ok = ~rep.unconverged
    assert ok.sum() >= len(s) // 2
    assert np.all(change[ok] < 2 * tol), (change[ok], rep.error[ok])
    # It refined: some pixels went past the first pair, and the last pair of each agrees.
    assert (rep.spacing < 0.5 / REFINE_FACTOR - 1e-12).any()
    assert np.all(rep.error[ok] <= tol)


def test_unconverged_pixels_are_reported():
    """With no refinement and a tolerance below what the first lattices reach, the
    unconverged pixels are exactly those where either successive pair of the three
    single lattices differs by more than it, and the result is the finest of them."""
    nm, model, s, t, J, frames = _setup(n=12, seed=5)
    out, rep = converged_reference(nm, model, s, t, J, frames, tolerance=1e-6, refinements=0)
    hs = [0.5, 0.5 / REFINE_FACTOR, 0.5 / REFINE_FACTOR / REFINE_FACTOR]   # as the driver divides
    lat = [S.shade_bump(nm, "reference", model, s, t, J, frames, reference_spacing=h) for h in hs]
    np.testing.assert_array_equal(out, lat[2])
    d = [np.max(np.abs(lat[i + 1] - lat[i]), axis=1) for i in range(2)]
    np.testing.assert_array_equal(rep.error, np.maximum(d[0], d[1]))
    np.testing.assert_array_equal(rep.unconverged, rep.error > 1e-6)
    assert rep.unconverged.sum() > 0 and rep.passes == 3
    summ = rep.summary()
    assert summ["unconverged"] == int(rep.unconverged.sum()) and summ["pixels"] == 12
    assert summ["rms_error_estimate"] == pytest.approx(np.sqrt(np.mean(rep.error ** 2)))


def test_capped_pixels_follow_the_kernel_count():
    """The driver's cap rule agrees with the kernel's own count (wide and narrow footprints)."""
    nm, model, s, t, J, frames = _setup(n=40, seed=7, scale=(0.2, 12.0))
    for cap, h in ((64, 0.5), (400, 0.25), (5000, 0.125)):
        st = S.BumpStats()
        S.shade_bump(nm, "reference", model, s, t, J, frames, reference_spacing=h, max_samples=cap, stats=st)
        pred = capped_pixels(J, sigma=0.5, spacing=h, max_samples=cap)
        assert 0 < pred.sum() < len(s) and pred.sum() == st.reference_capped, (cap, h)
    st = S.BumpStats()
    _, rep = converged_reference(nm, model, s, t, J, frames, max_samples=400, refinements=2, stats=st,
                                 tolerance=1e-6)
    assert rep.capped.any() and st.reference_capped == int(rep.capped.sum()) and st.pixels == len(s)
    # Pixels capped at the third lattice stop there; the others refine on.
    third = capped_pixels(J, sigma=0.5, spacing=0.5 / REFINE_FACTOR / REFINE_FACTOR, max_samples=400)
    assert third.any() and np.all(rep.spacing[third] >= 0.25 - 1e-12) and np.all(rep.capped[third])
    assert rep.spacing[~third].min() < 0.25 - 1e-12


@pytest.mark.parametrize("kw, msg", [({"tolerance": 0.0}, "tolerance"), ({"tolerance": float("nan")}, "tolerance"),
                                     ({"refinements": -1}, "refinements"), ({"refinements": 1.5}, "refinements")])
def test_bad_options(kw, msg):
    nm, model, s, t, J, frames = _setup(n=2)
    with pytest.raises(ValueError, match=msg):
        converged_reference(nm, model, s, t, J, frames, **kw)
