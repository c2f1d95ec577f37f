"""Bump shading: SBM / Toksvig / averaging against the shade-averaging reference (fourtex.bump.shading)."""

import dataclasses
import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

import fourtex.bump.shading as S
from fourtex.batch.jobs import sbm_job
from fourtex.bump.normalmap import NormalMap, load_normal_map
from fourtex.bump.sbm import sbm_pyramid
from fourtex.core.errors import FourtexError
from fourtex.preview.geometry import tangent_frames
from fourtex.preview.pipeline import build_pipeline, render
from fourtex.preview.scene import SceneError, load_scene, loads_scene
from fourtex.preview.stages.lighting import scene_shading
from helpers import GROUND_PLANE, ROOT, plane_scene

SCENES = ROOT / "samples" / "scenes"
CROP = 32


def crop(scene, n=CROP):
    """The central n x n pixels of the scene at its own resolution (same footprints, fewer pixels)."""
    W, H = scene.camera.size
    fov = 2 * math.degrees(math.atan(math.tan(math.radians(scene.camera.fov) / 2) * n / H))
    return dataclasses.replace(scene, camera=dataclasses.replace(scene.camera, fov=fov, size=(n, n)))


def variant(scene, scale=None, **extra):
    o = scene.objects[0]
    prim = o.primitive if scale is None else dataclasses.replace(o.primitive, uv_scale=np.array([scale, scale]))
    o = dataclasses.replace(o, extra={**o.extra, **extra}, primitive=prim)
    return dataclasses.replace(scene, objects=(o,) + tuple(scene.objects[1:]))


def rmse(a, b):
    return float(np.sqrt(np.mean((a - b) ** 2)))


_ERRORS = {}


#: The claims are measured against a reference sampled every quarter texel: the default
#: half texel is itself ~0.010 RMSE away from it on these crops (test below), as much as
#: the best SBM rows' error.
CLAIM_SPACING = 0.25


def errors(name, scale=16.0):
    """RMSE of every method against the reference on the cropped scene (cached per scene)."""
    key = (name, scale)
    if key not in _ERRORS:
        sc = crop(load_scene(SCENES / f"bump_{name}.toml"))
        ref = render(variant(sc, scale, bump="reference", bump_reference_spacing=CLAIM_SPACING,
                             bump_reference_converge=False)).image
        out = {"reference": ref}
        for m in ("average", "toksvig"):
            out[m] = rmse(render(variant(sc, scale, bump=m)).image, ref)
        for k in (1, 2, 4, 8, 16, 32):
            out[k] = rmse(render(variant(sc, scale, bump="sbm", vectors=k)).image, ref)
        _ERRORS[key] = out
    return _ERRORS[key]


@pytest.mark.parametrize("name", ["grid", "reeded"])
def test_sbm_beats_toksvig_and_average(name):
    e = errors(name)
    for k in (4, 8, 16, 32):
        assert e[k] < e["toksvig"] and e[k] < e["average"], (k, e)


@pytest.mark.parametrize("name", ["grid", "reeded"])
def test_sbm_error_falls_with_k(name):
    e = errors(name)
    assert e[1] > e[2] > e[4] > e[8], e


@pytest.mark.parametrize("name", ["grid", "reeded"])
def test_reference_converges_with_its_spacing(name):
    """Halving the reference's sample spacing changes it less each time (a converging
    sum), and the quarter-texel reference the claims use is within 0.01 of the eighth."""
    sc = crop(load_scene(SCENES / f"bump_{name}.toml"), 12)
    refs = [render(variant(sc, 16.0, bump="reference", bump_reference_spacing=h, bump_reference_converge=False)).image
            for h in (0.5, 0.25, 0.125)]
    d1, d2 = rmse(refs[0], refs[1]), rmse(refs[1], refs[2])
    # Measured: reeded 0.0056 then 0.0041 (slow: the reeds' V creases and the sun's rim
    # are discontinuities under the lattice); grid converges faster.
    assert d2 < 0.8 * d1, (d1, d2)
    assert d2 < 0.01, (d1, d2)


def test_isotropic_lobes_lose_on_reeds():
    """Why SBM lobes carry a covariance: with the thesis's isotropic lobes (``bump_taps = 1``)
    the reeded crop fails both claims -- a reed's groups are 1-D arcs of normals, and an
    isotropic blur of their reflections reaches the sun and lamps off the arc -- while the
    anisotropic lobes (default) pass them (tests above)."""
    sc = crop(load_scene(SCENES / "bump_reeded.toml"))
    ref = errors("reeded")["reference"]
    iso = {k: rmse(render(variant(sc, 16.0, bump="sbm", vectors=k, bump_taps=1)).image, ref) for k in (2, 4)}
    e = errors("reeded")
    assert iso[4] > e["average"] and iso[2] > e[1], (iso, e)
    assert e[4] < 0.5 * iso[4], (iso, e)


@pytest.mark.parametrize("name", ["grid", "reeded"])
@pytest.mark.parametrize("model", ["envmap", "phong"])
def test_sbm_one_vector_is_toksvig_at_texel_centres(name, model):
    """With k = 1 each texel's single group is its whole block: at an integer LOD and a
    level texel centre (one tap, no blend) SBM with isotropic lobes (``taps = 1``) and
    Toksvig shade the same lobe (float32); SBM's covariance is all that differs. Both
    summarise the texel-centre normals: SBM learnt with ``learn_from = "texels"`` (the
    default continuous field has the wider spread of the bilinear field between them)."""
    img = load_normal_map(ROOT / "samples" / "normals" / f"{name}_normal.png")
    nm = NormalMap(img.path, "sbm", sbm_pyramid(img.normals(), vectors=1, learn_from="texels").levels, 1)
    sc = load_scene(SCENES / f"bump_{name}.toml")
    if model == "phong":
        sc = dataclasses.replace(sc, extra={"shading": "phong"})
    shading = scene_shading(sc)
    rng = np.random.default_rng(5)
    L = 3
    n = 64
    ix, iy = rng.integers(0, nm.width >> L, n), rng.integers(0, nm.height >> L, n)
    s = (ix + 0.5) / (nm.width >> L) + rng.integers(-3, 4, n)
    t = (iy + 0.5) / (nm.height >> L)
    J = np.tile(np.eye(2) * 2.0 ** L, (n, 1, 1))
    V = rng.normal(size=(n, 3)) + [0, 0, 2.0]
    V /= np.linalg.norm(V, axis=1, keepdims=True)
    frames = (np.tile([1.0, 0, 0], (n, 1)), np.tile([0, 1.0, 0], (n, 1)), np.tile([0, 0, 1.0], (n, 1)), V)
    a = S.shade_bump(nm, "sbm", shading, s, t, J, frames, vectors=1, taps=1)
    b = S.shade_bump(nm, "toksvig", shading, s, t, J, frames)
    np.testing.assert_allclose(a, b, rtol=2e-3, atol=2e-4)
    if name == "reeded":  # 1-D arcs: the covariance changes the shading
        aniso = S.shade_bump(nm, "sbm", shading, s, t, J, frames, vectors=1)
        assert not np.allclose(aniso, b, atol=1e-3)
    c = S.shade_bump(nm, "average", shading, s, t, J, frames)
    assert not np.allclose(c, b, atol=1e-3)  # spread matters on these maps


def test_enough_vectors_approach_the_reference():
    # The reeded map has 16 distinct normals per 16x16 block (one per column): with k >= 16
    # every group is a single normal (Q = 0). What is left against the reference is only
    # the in-between normals the bilinear reconstruction makes between columns (and at
    # each reed's V crease) -- a cross-check of frames, lobes and the reference sum.
    # Stated, as when first written, for the thesis's isotropic lobes (bump_taps = 1)
    # against the default half-texel reference. (Anisotropic k = 4..8 arcs now do better
    # than k = 16: they fill in that continuum -- see the claims tests.) Texel-centre
    # learning (``sbm_learn_from = "texels"``) and the single half-texel lattice, as then.
    sc = crop(load_scene(SCENES / "bump_reeded.toml"))
    ref = render(variant(sc, 16.0, bump="reference", bump_reference_converge=False)).image
    e = {m: rmse(render(variant(sc, 16.0, bump=m)).image, ref) for m in ("average", "toksvig")}
    for k in (1, 2, 4, 8, 16, 32):
        e[k] = rmse(render(variant(sc, 16.0, bump="sbm", vectors=k, bump_taps=1, sbm_learn_from="texels")).image, ref)
    others = min(e["average"], e["toksvig"], e[1], e[2], e[4], e[8])
    assert e[16] < 0.25 * others and e[32] < 0.25 * others, e
    assert abs(e[16] - e[32]) < 1e-4  # no more groups to learn


def test_flat_normal_map_is_the_plain_mirror(tmp_path):
    """A flat normal map shades exactly like the geometric normal (every method)."""
    from PIL import Image

    Image.fromarray(np.full((8, 8, 3), (128, 128, 255), np.uint8)).save(tmp_path / "flat.png")
    src = (SCENES / "bump_grid.toml").read_text()
    src = src.replace('"../normals/grid_normal.png"', f'"{tmp_path / "flat.png"}"')
    src = src.replace('"../env/sky.exr"', f'"{SCENES.parent / "env" / "sky.exr"}"')
    sc = crop(loads_scene(src, base_dir=SCENES), 12)
    o = sc.objects[0]
    plain = dataclasses.replace(sc, objects=(dataclasses.replace(o, extra={}),))
    ref = render(plain).image
    for m in S.BUMP_METHODS:
        img = render(variant(sc, bump=m)).image
        # (128, 128, 255) decodes to a normal 0.2 degrees off (0, 0, 1).
        assert rmse(img, ref) < 0.01, m


def test_stages_only_when_asked():
    sc = load_scene(SCENES / "bump_grid.toml", size=(4, 4))
    assert {"bump", "lighting"} <= set(s.name for s in build_pipeline(sc))
    o = sc.objects[0]
    no_bump = dataclasses.replace(sc, objects=(dataclasses.replace(o, extra={}),))
    names = [s.name for s in build_pipeline(no_bump)]
    assert "bump" not in names and "lighting" in names  # shading = envmap still lights it
    plain = dataclasses.replace(no_bump, extra={})
    names = [s.name for s in build_pipeline(plain)]
    assert "bump" not in names and "lighting" not in names
    r = render(sc)
    assert r.stats.stage_names == [s.name for s in build_pipeline(sc)]
    assert np.all(np.isfinite(r.image))


def test_tangent_frames_follow_st():
    """T is dP/ds, B is -dP/dt (by finite differences of the primitives' own parameters)."""
    from fourtex.preview.geometry import Box, Plane, Sphere

    rng = np.random.default_rng(3)
    for prim in (Plane([0, 0, 0], [2, 0, 0], [0, 0, 1], uv_scale=[3.0, -2.0]),
                 Sphere([0, 0, 0], 1.5, rotate=[10, 20, 30]), Box([0, 0, 0], [1, 2, 3], rotate=[5, 0, 40])):
        n = 20
        if isinstance(prim, Plane):
            P = prim.origin + rng.random((n, 1)) * prim.edge_u + rng.random((n, 1)) * prim.edge_v
            face = np.zeros(n, np.int8)
        elif isinstance(prim, Sphere):
            d = rng.normal(size=(n, 3))
            P = prim.center + prim.radius * d / np.linalg.norm(d, axis=1, keepdims=True)
            face = np.zeros(n, np.int8)
        else:
            P = np.tile(prim.center + prim.R @ np.array([0.5, 0.1, -0.3]), (n, 1))
            P = P + (prim.R @ np.array([0.0, 0.0, 0.0]))
            face = np.zeros(n, np.int8)  # +X face: local x = half
            loc = np.column_stack([np.full(n, 0.5), rng.uniform(-0.9, 0.9, n), rng.uniform(-1.4, 1.4, n)])
            P = prim.center + loc @ prim.R.T
        ab, G, nrm = prim.param(P, face)
        view = nrm + 0.3  # some viewer on the normal's side
        view /= np.linalg.norm(view, axis=1, keepdims=True)
        T, B, N = tangent_frames(prim, P, face, view)
        for a in (T, B, N):
            np.testing.assert_allclose(np.linalg.norm(a, axis=1), 1.0, atol=1e-12)
        np.testing.assert_allclose(np.abs(np.einsum("nk,nk->n", N, nrm)), 1.0, atol=1e-9)
        # Moving along T raises s; along B lowers t; both stay in the tangent plane.
        h = 1e-6
        st0 = prim.st(prim.param(P, face)[0])
        stT = prim.st(prim.param(P + h * T, face)[0])
        stB = prim.st(prim.param(P + h * B, face)[0])
        assert np.all(stT[:, 0] - st0[:, 0] > 0) and np.allclose(stT[:, 1], st0[:, 1], atol=1e-9)
        assert np.all(stB[:, 1] - st0[:, 1] < 0)
        assert np.all(np.einsum("nk,nk->n", N, view) >= 0)


BAD = [
    ("bump", '"bumpy"', "object[0].bump"),
    ("vectors", "0", "object[0].vectors"),
    ("vectors", '"many"', "object[0].vectors"),
    ("bump_scale", "-1.0", "object[0].bump_scale"),
    ("normal_map", '"missing.png"', "object[0].normal_map"),
    ("bump_max_samples", "3", "object[0].bump_max_samples"),
    ("bump_taps", "0", "object[0].bump_taps"),
    ("bump_taps", "257", "object[0].bump_taps"),
    ("bump_taps", "2.5", "object[0].bump_taps"),
    ("bump_taps", "true", "object[0].bump_taps"),
    ("bump_reference_spacing", "0.0", "object[0].bump_reference_spacing"),
    ("bump_reference_spacing", "0.75", "object[0].bump_reference_spacing"),
    ("bump_reference_converge", '"yes"', "object[0].bump_reference_converge"),
    ("bump_reference_tolerance", "0.0", "object[0].bump_reference_tolerance"),
    ("bump_reference_tolerance", "2.0", "object[0].bump_reference_tolerance"),
    ("sbm_learn_from", '"edges"', "object[0].sbm_learn_from"),
    ("bump_reference_sample", "0", "object[0].bump_reference_sample"),
    ("bump_reference_sample", "1.5", "object[0].bump_reference_sample"),
    ("bump_reference_sample", "true", "object[0].bump_reference_sample"),
]


GRID_NORMALS = ROOT / "samples" / "normals" / "grid_normal.png"


def _scene_text(obj_lines="", top="", normal_map=GRID_NORMALS):
    """An 8x8 view of a plane with ``normal_map`` (None: none), then the raw ``obj_lines`` of the plane."""
    return plane_scene(top=top, camera={"position": (0, 1, 1.5), "look_at": (0, 0, 0)}, origin=(-1, 0, -1),
                       normal_map=normal_map, more=obj_lines + "\n")


def test_sampled_reference_shades_a_lattice_of_the_frame():
    """``bump_reference_sample``: the converged reference on the lattice of pixels
    `reference_sample` picks (its report covers those, each equal to the full render's
    pixel), the rest of the plate black."""
    from fourtex.bump.reference import reference_sample

    base = _scene_text('bump = "reference"\nuv_scale = 4.0\nbump_reference_tolerance = 0.05')
    full = render(loads_scene(base, base_dir=ROOT))
    sampled = render(loads_scene(base + "bump_reference_sample = 16\n", base_dir=ROOT))
    W, H = 8, 8
    idx_all, rep_all = full.data["bump_reference"][0]
    idx, rep = sampled.data["bump_reference"][0]
    np.testing.assert_array_equal(idx, idx_all[reference_sample(idx_all, W, H, 16)])
    assert 0 < idx.size < idx_all.size and rep.error.shape == idx.shape
    a, b = full.image.reshape(-1, full.image.shape[-1]), sampled.image.reshape(-1, full.image.shape[-1])
    np.testing.assert_allclose(b[idx], a[idx], rtol=0, atol=1e-12)
    rest = np.setdiff1d(idx_all, idx)
    assert np.all(b[rest] == 0) and np.all(a[rest] > 0)


@pytest.mark.parametrize("key,value,path", BAD)
def test_bad_bump_keys(key, value, path):
    text = _scene_text(f"{key} = {value}", normal_map=None if key == "normal_map" else GRID_NORMALS)
    with pytest.raises(SceneError) as e:
        loads_scene(text, base_dir=ROOT)
    assert e.value.key == path


@pytest.mark.parametrize("top,path", [('shading = "glossy"', "shading"),
                                      ('environment = "nope.exr"', "environment"),
                                      ("[light]\nexponent = -2", "light.exponent"),
                                      ("[light]\ndirection = [0, 0, 0]", "light.direction"),
                                      ("[light]\nbrightness = 2", "light.brightness")])
def test_bad_shading_keys(top, path):
    with pytest.raises(SceneError) as e:
        loads_scene(_scene_text(top=top), base_dir=ROOT)
    assert e.value.key == path


def test_envmap_without_environment_and_bump_without_map():
    sc = loads_scene(_scene_text(top='shading = "envmap"'), base_dir=ROOT)
    with pytest.raises(SceneError) as e:
        render(sc)
    assert e.value.key == "environment"
    text = _scene_text('bump = "toksvig"', normal_map=None)
    with pytest.raises(SceneError) as e:
        render(loads_scene(text, base_dir=ROOT))
    assert e.value.key == "object[0].bump"


def test_render_preview_exit_2(tmp_path):
    from fourtex.cli.render import render_preview

    p = tmp_path / "bad.toml"
    p.write_text(_scene_text('bump = "bumpy"'))
    res = CliRunner().invoke(render_preview, [str(p), "-o", str(tmp_path / "o.png")])
    assert res.exit_code == 2, res.output
    assert "object[0].bump" in res.output


@pytest.mark.filterwarnings("ignore::fourtex.bump.shading.BumpSampleCapWarning")
@pytest.mark.parametrize("method", S.BUMP_METHODS)
def test_phong_methods_finite_and_bounded(method):
    sc = loads_scene(_scene_text(f'bump = "{method}"\nuv_scale = 8.0', top='shading = "phong"'), base_dir=ROOT)
    img = render(sc).image
    assert np.all(np.isfinite(img)) and img.min() >= 0
    # Normalised Blinn-Phong with Toksvig's factor never exceeds the light colour.
    assert img.max() <= 1.0 + 1e-12


def test_sbm_file_and_bundle_inputs(tmp_path):
    """An .sbm file used as is gives the same shading as the same pyramid learned in memory."""

    src = ROOT / "samples" / "normals" / "reeded_normal.png"
    sbm_job(src, tmp_path / "r.ftex" / "normals.sbm", {"vectors": 4})
    base = _scene_text("uv_scale = 8.0\nvectors = 4", top='shading = "phong"')
    a = render(loads_scene(base, base_dir=ROOT)).image
    for path in (tmp_path / "r.ftex" / "normals.sbm", tmp_path / "r.ftex"):
        text = base.replace(str(ROOT / "samples" / "normals" / "grid_normal.png"), str(path))
        b_scene = loads_scene(text.replace("vectors = 4", ""), base_dir=ROOT)
        assert b_scene.objects[0].extra["normal_map"].kind == "sbm"
        b = render(b_scene).image
        a2 = render(loads_scene(base.replace("grid_normal", "reeded_normal"), base_dir=ROOT)).image
        np.testing.assert_allclose(b, a2, atol=1e-5)
    assert a.shape == b.shape


def test_bump_compare_rows_and_plots(tmp_path):
    from fourtex.analysis.bump_compare import bump_rows, compare_bump_scene, is_bump_scene, write_bump_report

    sc = crop(load_scene(SCENES / "bump_grid.toml"), 16)
    assert is_bump_scene(sc)
    labels = [r.label for r in bump_rows()]
    assert labels == (["average", "toksvig"] + [f"sbm k={k}" for k in (1, 2, 4, 8, 16, 32)]
                      + ["sbm auto", "sbm auto iso"])
    res = compare_bump_scene(sc, runs=1, frames=2, quick=True, scales=(2, 16), crop=8)
    by = {r.label: r for r in res.rows}
    assert res.rows[0].label == "reference" and by["reference"].rmse == 0 and by["reference"].flicker == 0
    assert by["sbm k=16"].rmse < by["average"].rmse and by["sbm k=16"].rmse < by["toksvig"].rmse
    assert [d["k"] for d in res.k_sweep] == [1, 4, 16]
    assert {d["scale"] for d in res.scale_sweep} == {2.0, 16.0}
    written = {p.name for p in write_bump_report(res, tmp_path, scene_name="bump_grid")}
    assert {"results.json", "results.md", "pareto.png", "contact_sheet.png", "error_vs_k.png",
            "error_vs_scale.png", "bump_sweeps.json", "bump_sweeps.md"} <= written
    # The converged reference's noise floor: reported, and rows within 2x of it tied (≈).
    ex = by["reference"].extra
    assert ex["truth"] == "reference" and 0 < ex["noise_floor"] <= ex["max_error_estimate"]
    # Quick's reference converges on a lattice of pixels (here 1024 of a 16 x 16 crop: all of
    # them, test_sampled_reference_shades_a_lattice_of_the_frame has fewer), every row measured there.
    cost = ex["reference_cost"]
    assert cost["cpu_seconds"] > 0 and cost["wall_seconds"] > 0 and "bump_reference_sample = 1024" in cost["scope"]
    assert cost["pixels"] == by["average"].pixels == by["reference"].pixels > 0
    md = (tmp_path / "results.md").read_text(encoding="utf-8")
    assert "Noise floor (reference)" in md and "≈" in md
    meta = json.loads((tmp_path / "results_meta.json").read_text())
    assert meta["noise_floors"]["reference"] == pytest.approx(ex["noise_floor"])
    with pytest.raises(FourtexError, match="no object has a normal_map: nothing to compare"):
        compare_bump_scene(dataclasses.replace(sc, objects=(dataclasses.replace(sc.objects[0], extra={}),)))


@pytest.mark.filterwarnings("ignore::fourtex.bump.shading.BumpSampleCapWarning")
@pytest.mark.parametrize("shape", [(1, 1), (1, 7), (5, 3), (13, 16)])
@pytest.mark.parametrize("method", S.BUMP_METHODS)
def test_tiny_and_odd_maps_to_the_horizon(tmp_path, shape, method):
    """Any map size, every method, an infinite plane reaching the horizon: finite, >= 0."""
    from PIL import Image

    rng = np.random.default_rng(sum(shape))
    px = rng.integers(0, 256, shape + (3,), dtype=np.uint8)
    px[..., 2] = np.maximum(px[..., 2], 140)
    Image.fromarray(px).save(tmp_path / "n.png")
    sky = SCENES.parent / "env" / "sky.exr"
    text = plane_scene(top=f'shading = "envmap"\nenvironment = "{sky}"',
                       camera={"position": (0, 1, 0), "look_at": (0, 0.2, -3), "size": (12, 10)}, **GROUND_PLANE,
                       normal_map=tmp_path / "n.png", bump=method, uv_scale=3.0, bump_max_samples=4096)
    r = render(loads_scene(text, base_dir=tmp_path))
    assert np.all(np.isfinite(r.image)) and r.image.min() >= 0
    assert r.stats.misses > 0 and r.stats.hits > 0  # sky above the horizon, plane below


# ----------------------------------------------------------------- anisotropic lobes


def _single_block_map(normals):
    """A NormalMap over the given (H, W, 3) normals (SBM learned in memory)."""
    return NormalMap.from_normals(normals, "<test>")


def _arc(half_angle, n=64, axis=(0.0, 1.0, 0.0)):
    """n normals evenly over an arc of +-half_angle about z, rotating about ``axis`` (tangent space)."""
    ang = (np.arange(n) + 0.5) / n * 2 * half_angle - half_angle
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    tan = np.cross(a, [0.0, 0.0, 1.0])
    return np.cos(ang)[:, None] * np.array([0.0, 0.0, 1.0]) + np.sin(ang)[:, None] * tan


def _upward_frames(n, view):
    """Plate facing +y (world): T = +x, B = -z, N = +y; the given view vector for every pixel."""
    V = np.tile(np.asarray(view, float) / np.linalg.norm(view), (n, 1))
    return (np.tile([1.0, 0, 0], (n, 1)), np.tile([0, 0, -1.0], (n, 1)), np.tile([0, 1.0, 0], (n, 1)), V)


def _whole_block_lookup(nm, model, frames, taps):
    """Shade the 1x1 top level (one group: every normal of the map) at its texel centre."""
    L = int(math.log2(nm.width))
    n = frames[0].shape[0]
    J = np.tile(np.eye(2) * 2.0 ** L, (n, 1, 1))
    return S.shade_bump(nm, "sbm", model, np.full(n, 0.5), np.full(n, 0.5), J, frames, vectors=1, taps=taps)


@pytest.mark.parametrize("half", [0.05, 0.6, 1.5])
@pytest.mark.parametrize("taps", [1, 2, 5, 16, 64, 256])
@pytest.mark.parametrize("model_name", ["envmap", "phong"])
def test_lobe_taps_keep_the_weight(taps, model_name, half):
    """Tap weights sum to the lobe weight: an environment whose every level is one constant
    comes back exactly, whatever the taps; phong stays finite and within [0, 1]."""
    sc = load_scene(SCENES / "bump_reeded.toml")
    if model_name == "phong":
        sc = dataclasses.replace(sc, extra={"shading": "phong"})
    model = scene_shading(sc)
    if model_name == "envmap":
        model = dataclasses.replace(model, env=dataclasses.replace(model.env, data=np.full_like(model.env.data, 0.75)))
    nm = _single_block_map(_arc(half)[None, :, :])
    rng = np.random.default_rng(2)
    V = rng.normal(size=(16, 3)) + [0, 2.0, 0]
    frames = _upward_frames(16, [0, 1, 0])[:3] + (V / np.linalg.norm(V, axis=1, keepdims=True),)
    out = _whole_block_lookup(nm, model, frames, taps)
    assert np.all(np.isfinite(out))
    if model_name == "envmap":
        np.testing.assert_allclose(out, 0.75, rtol=1e-12)
    else:
        assert np.all(out >= 0) and np.all(out <= 1.0 + 1e-9)


def test_anisotropic_lobe_matches_the_arc_it_summarises():
    """One group holding a uniform arc of normals (a reed seen from afar): its anisotropic
    lobe shades like the average of the arc's sharp reflections, far closer than the same
    group as an isotropic lobe (thesis model, taps = 1) -- in the sample sky with its sun."""
    from fourtex.bump.envmap import sample_env

    model = scene_shading(load_scene(SCENES / "bump_reeded.toml"))
    view = [0.0, 0.55, 0.835]  # from the front, 33 degrees above the plate
    for half, axis in ((0.35, (0, 1, 0)), (0.5, (1, 0, 0)), (0.25, (1, 1, 0))):
        arc = _arc(half, n=256, axis=axis)
        nm = _single_block_map(arc[None, :, :])
        frames = _upward_frames(1, view)
        T, B, N, V = (f[0] for f in frames)
        # Truth: every member's sharp mirror reflection, read at the map's own resolution.
        fine = _arc(half, n=4096, axis=axis)
        world = fine[:, :1] * T + fine[:, 1:2] * B + fine[:, 2:] * N
        R = 2 * (world @ V)[:, None] * world - V
        truth = sample_env(model.env, R).mean(axis=0)
        got = {taps: _whole_block_lookup(nm, model, frames, taps)[0] for taps in (1, 64)}
        e_iso, e_aniso = (float(np.sqrt(np.mean((got[t] - truth) ** 2))) for t in (1, 64))
        # Measured: 3e-4 / 3e-3 / 1.4e-4 against 0.15 / 0.30 / 0.075 isotropic.
        assert e_aniso < 0.05 * e_iso, (half, axis, e_aniso, e_iso, truth, got)
        assert e_aniso < 0.02 * float(np.mean(truth)), (half, axis, e_aniso, truth)


def test_anisotropic_phong_lobe_matches_its_arc():
    """Phong: the arc group's taps (Toksvig's factor on each) shade like the average of the
    arc's sharp Blinn-Phong highlights, closer than the isotropic lobe."""
    sc = load_scene(SCENES / "bump_reeded.toml")
    sc = dataclasses.replace(sc, extra={"shading": "phong", "light": {"direction": (0.0, 1.0, -0.4),
                                                                      "color": (1.0,), "exponent": 64.0}})
    model = scene_shading(sc)
    view = [0.0, 0.55, 0.835]
    for half, axis in ((0.3, (0, 1, 0)), (0.5, (1, 0, 0))):
        nm = _single_block_map(_arc(half, n=256, axis=axis)[None, :, :])
        frames = _upward_frames(1, view)
        T, B, N, V = (f[0] for f in frames)
        fine = _arc(half, n=4096, axis=axis)
        world = fine[:, :1] * T + fine[:, 1:2] * B + fine[:, 2:] * N
        h = model.light_dir + V
        h /= np.linalg.norm(h)
        truth = float(np.mean(np.maximum(world @ h, 0) ** model.exponent))
        iso, aniso = (float(_whole_block_lookup(nm, model, frames, t)[0, 0]) for t in (1, 64))
        assert abs(aniso - truth) < 0.3 * abs(iso - truth), (half, axis, aniso, iso, truth)
        assert abs(aniso - truth) < 0.1 * truth, (half, axis, aniso, iso, truth)
