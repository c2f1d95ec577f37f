"""The converged shade-averaging reference (fourtex.bump.reference)."""

import numpy as np
import pytest

import fourtex.bump.shading as S
from fourtex.bump import reference_tiles
from fourtex.bump.envbound import cone_bound, max_mip
from fourtex.bump.envmap import sample_env
from fourtex.bump.normalmap import load_normal_map
from fourtex.bump.reference import REFINE_FACTOR, capped_pixels, converged_reference, reference_sample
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


def _lattice_reference(nm, model, s, t, J, frames, dx, dy, pixel_angle=0.0, sigma=0.5, offset=0.0):
    """Independent numpy shade averaging: the Gaussian pixel filter over |J^-1 (p - p0)| <= 3 sigma
    on the texel lattice ((qx + offset) dx, (qy + offset) dy), renormalised bilinear normals,
    mirrored about the view vector and read from the environment at the pixel ray's own blur."""
    N = nm.normals(1.0)
    H, W = N.shape[:2]
    T, B, Nn, V = frames
    out = np.empty((len(s), model.channels))
    for i in range(len(s)):
        u0 = (s[i] % 1.0) * W - 0.5
        w0 = (t[i] % 1.0) * H - 0.5
        Ji = np.linalg.inv(J[i])
        R = 3.0 * sigma
        hu = R * np.hypot(J[i, 0, 0], J[i, 0, 1])
        hv = R * np.hypot(J[i, 1, 0], J[i, 1, 1])
        qx = (np.arange(np.ceil((u0 - hu) / dx) - 1, np.floor((u0 + hu) / dx) + 1) + offset) * dx
        qy = (np.arange(np.ceil((w0 - hv) / dy) - 1, np.floor((w0 + hv) / dy) + 1) + offset) * dy
        u, v = np.meshgrid(qx, qy)
        XY = np.einsum("ij,jn->in", Ji, np.stack([u.ravel() - u0, v.ravel() - w0]))
        q = np.sum(XY ** 2, axis=0)
        keep = q <= R * R
        u, v, g = u.ravel()[keep], v.ravel()[keep], np.exp(-q[keep] / (2 * sigma ** 2))
        x0, y0 = np.floor(u), np.floor(v)
        fx, fy = (u - x0)[:, None], (v - y0)[:, None]
        ix, iy = x0.astype(int) % W, y0.astype(int) % H
        n = ((1 - fx) * (1 - fy) * N[iy, ix] + fx * (1 - fy) * N[iy, (ix + 1) % W]
             + (1 - fx) * fy * N[(iy + 1) % H, ix] + fx * fy * N[(iy + 1) % H, (ix + 1) % W])
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        wn = n[:, :1] * T[i] + n[:, 1:2] * B[i] + n[:, 2:] * Nn[i]
        wn /= np.linalg.norm(wn, axis=1, keepdims=True)
        r = 2 * (wn @ V[i])[:, None] * wn - V[i]
        ray_var = (sigma * pixel_angle) ** 2
        rad = sample_env(model.env, r, 1.0 / ray_var if ray_var > 0 else np.inf)
        out[i] = g @ rad / g.sum()
    return out


def test_converged_reference_is_within_its_estimate_of_the_exact_one():
    """The reeded map's normals do not vary along t, so a lattice of 1/256 texel along s and
    1/2 along t (the Gaussian is >= 1.5 texels wide: its lattice sum is exact) is the exact
    reference. The converged one is within its RMS error estimate of it; converged pixels
    within twice the tolerance; tiled (wide) and per-pixel (narrow) footprints both occur,
    and the sun's streak made some tiled pixels split their nodes."""
    nm, model, s, t, J, frames = _setup()
    assert np.all(np.diff(nm.normals(1.0), axis=0) == 0)
    tol = 2e-2
    out, rep = converged_reference(nm, model, s, t, J, frames, tolerance=tol, pixel_angle=PIXEL_ANGLE)
    exact = _lattice_reference(nm, model, s, t, J, frames, 1 / 256, 0.5, pixel_angle=PIXEL_ANGLE)
    change = np.max(np.abs(exact - out), axis=1)
    assert np.sqrt(np.mean(change ** 2)) < np.sqrt(np.mean(rep.error ** 2)), (change, rep.error)
    ok = ~rep.unconverged
    assert ok.sum() >= len(s) // 2 and not rep.capped.any()
    assert np.all(change[ok] < 2 * tol), (change[ok], rep.error[ok])
    tiled = rep.spacing < 0.5 / 2 - 1e-12          # the tiled levels reach h / 4 along the axis
    assert 0 < tiled.sum() < len(s)
    assert (rep.spacing < 0.5 / 16 - 1e-12).any()  # split at least once
    assert np.all(rep.error[ok] <= tol)


def test_unconverged_pixels_are_reported(monkeypatch):
    """With no refinement, no tame roots (each shades its three levels) and a tolerance
    below what the first levels reach, a tiled pixel's estimate is the midpoint lattice of
    h / 4 along s and h along t (the reeded map turns along s only: every node's axis), a
    per-pixel one the third single lattice h / 2; the unconverged pixels are exactly those
    whose estimate exceeds the tolerance."""
    monkeypatch.setattr(reference_tiles, "TAME", 0.0)
    nm, model, s, t, J, frames = _setup(n=12, seed=5)
    out, rep = converged_reference(nm, model, s, t, J, frames, tolerance=1e-6, refinements=0)
    tiled = rep.spacing < 0.25 - 1e-12
    assert 0 < tiled.sum() < 12
    m = np.flatnonzero(tiled)
    lat = _lattice_reference(nm, model, s[m], t[m], J[m], tuple(f[m] for f in frames), 0.125, 0.5, offset=0.5)
    np.testing.assert_allclose(out[m], lat, rtol=0, atol=1e-12)
    m = np.flatnonzero(~tiled)
    hs = [0.5, 0.5 / REFINE_FACTOR, 0.5 / REFINE_FACTOR / REFINE_FACTOR]   # as the driver divides
    sub = tuple(f[m] for f in frames)
    lats = [S.shade_bump(nm, "reference", model, s[m], t[m], J[m], sub, reference_spacing=h) for h in hs]
    np.testing.assert_array_equal(out[m], lats[2])
    d = [np.max(np.abs(lats[i + 1] - lats[i]), axis=1) for i in range(2)]
    np.testing.assert_array_equal(rep.error[m], np.maximum(d[0], d[1]))
    np.testing.assert_array_equal(rep.unconverged, rep.error > 1e-6)
    assert rep.unconverged.sum() > 0 and rep.passes == 3
    summ = rep.summary()
    assert summ["unconverged"] == int(rep.unconverged.sum()) and summ["pixels"] == 12
    assert summ["rms_error_estimate"] == pytest.approx(np.sqrt(np.mean(rep.error ** 2)))


def test_max_mip_bounds_every_reading_in_a_cone():
    """The max mip holds 2 x 2 maxima down to 1 x 1, and every level-0 reading (bilinear, max
    channel) inside a cone is at most its bound; away from the sun the bound is below it."""
    sc = load_scene(SCENES / "bump_reeded.toml")
    env = scene_shading(sc).env
    mip = max_mip(env)
    data, offs, ws, hs = mip.data, mip.offsets, mip.widths, mip.heights
    lv0 = env.level(0).max(axis=2)
    assert ws[0] == lv0.shape[1] and hs[0] == lv0.shape[0] and ws[-1] == 1 and hs[-1] == 1
    assert data[offs[-1]] == lv0.max()
    # Level 1 texel (i, j) is the max of level 0's 2 x 2 block.
    l1 = data[offs[1]:offs[1] + ws[1] * hs[1]].reshape(hs[1], ws[1])
    np.testing.assert_array_equal(l1, lv0.reshape(hs[1], 2, ws[1], 2).max(axis=(1, 3)))
    # Cones of 1e-3..0.3 rad around random axes (some through the sun, the poles, the seam).
    rng = np.random.default_rng(0)
    axes = rng.normal(size=(200, 3))
    axes[:20] = [0.0, 1.0, 0.0]
    sun = np.unravel_index(lv0.argmax(), lv0.shape)
    th, ph = (sun[0] + 0.5) / hs[0] * np.pi, ((sun[1] + 0.5) / ws[0] - 0.5) * 2 * np.pi
    axes[20:40] = [np.sin(th) * np.sin(ph), np.cos(th), -np.sin(th) * np.cos(ph)]
    axes[40:60] = [0.0, 0.3, 1.0]                                  # phi = pi: the seam
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    axes[20:40] += rng.normal(scale=0.03, size=(20, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    rho = 10 ** rng.uniform(-3, -0.5, 200)
    bound = cone_bound(env, axes, rho)
    for a, r, b in zip(axes, rho, bound, strict=True):
        e = rng.normal(size=(2000, 3))
        e -= (e @ a)[:, None] * a
        e /= np.linalg.norm(e, axis=1, keepdims=True)
        ang = r * np.sqrt(rng.random(2000))
        d = np.cos(ang)[:, None] * a + np.sin(ang)[:, None] * e
        assert sample_env(env, d).max() <= b + 1e-12
    assert bound.min() < 0.5 * lv0.max() and (bound == lv0.max()).sum() >= 10   # tight away from the sun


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


def test_reference_sample_is_a_lattice_of_the_frame():
    """About ``count`` pixels of the frame, every s-th column and row, the same pixels
    whatever subset of the frame is asked about; None keeps every pixel."""
    W, H = 128, 96
    every = np.arange(W * H)
    keep = reference_sample(every, W, H, 1024)
    x, y = every % W, every // W
    s = int(np.ceil(np.sqrt(W * H / 1024)))
    np.testing.assert_array_equal(keep, (x % s == 0) & (y % s == 0))
    assert 1024 / 4 < keep.sum() == -(-W // s) * -(-H // s) <= 1024 * 1.1
    some = np.random.default_rng(0).choice(every, 500, replace=False)
    np.testing.assert_array_equal(reference_sample(some, W, H, 1024), keep[some])
    assert reference_sample(some, W, H, None).all() and reference_sample(some, W, H, 10 ** 9).all()
    with pytest.raises(ValueError, match="count must be an integer >= 1"):
        reference_sample(some, W, H, 0)


def test_report_states_the_cost_and_the_bar_shows_progress(capsys):
    """The report carries the call's CPU and wall seconds; progress=True draws a bar on
    stderr (pixels done of 6, tqdm's rate and ETA), progress=False none."""
    nm, model, s, t, J, frames = _setup(n=6, seed=2)
    _, rep = converged_reference(nm, model, s, t, J, frames, tolerance=0.05, progress=True)
    err = capsys.readouterr().err
    assert "bump reference" in err and "/6 [" in err and "px/s" in err
    assert rep.cpu_seconds > 0 and rep.wall_seconds > 0
    assert rep.summary()["cpu_seconds"] == rep.cpu_seconds
    converged_reference(nm, model, s, t, J, frames, tolerance=0.05, progress=False)
    assert "bump reference" not in capsys.readouterr().err
