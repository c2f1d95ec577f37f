"""Bump shading: SBM / Toksvig / averaging against the shade-averaging reference (fourtex.shading)."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import fourtex.shading as S  # registers the bump and lighting stages and keys
from fourtex.render import build_pipeline, render
from fourtex.scene import SceneError, load_scene, loads_scene

ROOT = Path(__file__).resolve().parents[1]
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


def errors(name, scale=16.0):
    """RMSE of every method against the reference on the cropped scene (cached per scene)."""
    key = (name, scale)
    if key not in _ERRORS:
        sc = crop(load_scene(SCENES / f"bump_{name}.toml"))
        ref = render(variant(sc, scale, bump="reference")).image
        out = {"reference": ref}
        for m in ("average", "toksvig"):
            out[m] = rmse(render(variant(sc, scale, bump=m)).image, ref)
        for k in (1, 2, 4, 8, 16, 32):
            out[k] = rmse(render(variant(sc, scale, bump="sbm", vectors=k)).image, ref)
        _ERRORS[key] = out
    return _ERRORS[key]


# The reeded scene fails both claims on its centre (32, 64 and 96 pixel crops alike) with
# the isotropic-lobe shading model (SPEC §10: one spread Q per group): every SBM group of
# a reed is a 1-D arc of normals, and the isotropic vMF blur of its reflection reaches the
# bright sun, lamps and horizon edge that lie off the arc. Not the learning: equal-count
# groups built by hand do no better (k=4 worse, k=8 within 12%). On the full frame the
# claims hold for k = 1..8. Kept strict so that a fix shows up.
_REEDED_XFAIL = pytest.mark.xfail(strict=True, reason="isotropic vMF lobes vs 1-D reed arcs (see report)")


@pytest.mark.parametrize("name", ["grid", pytest.param("reeded", marks=_REEDED_XFAIL)])
def test_sbm_beats_toksvig_and_average(name):
    e = errors(name)
    for k in (4, 8, 16, 32):
        assert e[k] < e["toksvig"] and e[k] < e["average"], (k, e)


@pytest.mark.parametrize("name", ["grid", pytest.param("reeded", marks=_REEDED_XFAIL)])
def test_sbm_error_falls_with_k(name):
    e = errors(name)
    assert e[1] > e[2] > e[4] > e[8], e


def test_reeded_failure_is_the_hdr_sun_in_isotropic_lobe_tails(tmp_path):
    """Diagnosis of the xfail above: clamp the sky's radiance to 2 (the sun is 60) and the
    reeded claims hold — the true reflections in this crop never reach the sun, but the
    isotropic vMF tails of SBM/Toksvig lobes do, and an HDR sun dominates the error."""
    import dataclasses as dc

    from fourtex.io import read_image, write_image

    sky = read_image(ROOT / "samples" / "env" / "sky.exr").pixels
    assert sky.max() > 50  # the HDR sun this test is about
    write_image(tmp_path / "sky_ldr.exr", np.minimum(sky, 2.0))
    sc = crop(load_scene(SCENES / "bump_reeded.toml"))
    sc = dc.replace(sc, extra={**sc.extra, "environment": tmp_path / "sky_ldr.exr"})
    ref = render(variant(sc, 16.0, bump="reference")).image
    e = {m: rmse(render(variant(sc, 16.0, bump=m)).image, ref) for m in ("average", "toksvig")}
    for k in (1, 2, 4, 8):
        e[k] = rmse(render(variant(sc, 16.0, bump="sbm", vectors=k)).image, ref)
    assert e[1] > e[2] > e[4], e
    for k in (4, 8):
        assert e[k] < 0.5 * min(e["toksvig"], e["average"]), e


@pytest.mark.parametrize("name", ["grid", "reeded"])
@pytest.mark.parametrize("model", ["envmap", "phong"])
def test_sbm_one_vector_is_toksvig_at_texel_centres(name, model):
    """With k = 1 each texel's single group is its whole block: at an integer LOD and a
    level texel centre (one tap, no blend) SBM and Toksvig shade the same lobe (float32)."""
    nm = S.load_normal_map(ROOT / "samples" / "normals" / f"{name}_normal.png")
    sc = load_scene(SCENES / f"bump_{name}.toml")
    if model == "phong":
        sc = dataclasses.replace(sc, extra={"shading": "phong"})
    shading = S.scene_shading(sc)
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
    a = S.shade_bump(nm, "sbm", shading, s, t, J, frames, vectors=1)
    b = S.shade_bump(nm, "toksvig", shading, s, t, J, frames)
    np.testing.assert_allclose(a, b, rtol=2e-3, atol=2e-4)
    c = S.shade_bump(nm, "average", shading, s, t, J, frames)
    assert not np.allclose(c, b, atol=1e-3)  # spread matters on these maps


def test_enough_vectors_approach_the_reference():
    # The reeded map has 16 distinct normals per 16x16 block (one per column): with k >= 16
    # every group is a single normal (Q = 0). What is left against the reference is only
    # the band of in-between normals the bilinear reconstruction makes at each reed's V
    # crease -- a cross-check of frames, lobes and the reference sum.
    e = errors("reeded")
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
    from fourtex.geometry import Box, Plane, Sphere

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
        T, B, N = S.tangent_frames(prim, P, face, view)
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
]


def _scene_text(obj_lines="", top=""):
    return f"""
{top}
[camera]
position = [0, 1, 1.5]
look_at = [0, 0, 0]
size = [8, 8]
[[object]]
type = "plane"
origin = [-1, 0, -1]
edge_u = [2, 0, 0]
edge_v = [0, 0, 2]
normal_map = "{ROOT / 'samples' / 'normals' / 'grid_normal.png'}"
{obj_lines}
"""


@pytest.mark.parametrize("key,value,path", BAD)
def test_bad_bump_keys(key, value, path):
    text = _scene_text(f"{key} = {value}").replace(
        f'normal_map = "{ROOT / "samples" / "normals" / "grid_normal.png"}"\nnormal_map', "normal_map")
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
    text = _scene_text('bump = "toksvig"').replace(
        f'normal_map = "{ROOT / "samples" / "normals" / "grid_normal.png"}"', "")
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


@pytest.mark.filterwarnings("ignore::fourtex.shading.BumpSampleCapWarning")
@pytest.mark.parametrize("method", S.BUMP_METHODS)
def test_phong_methods_finite_and_bounded(method):
    sc = loads_scene(_scene_text(f'bump = "{method}"\nuv_scale = 8.0', top='shading = "phong"'), base_dir=ROOT)
    img = render(sc).image
    assert np.all(np.isfinite(img)) and img.min() >= 0
    # Normalised Blinn-Phong with Toksvig's factor never exceeds the light colour.
    assert img.max() <= 1.0 + 1e-12


def test_sbm_file_and_bundle_inputs(tmp_path):
    """An .sbm file used as is gives the same shading as the same pyramid learned in memory."""
    from fourtex.sbm import sbm_job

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
    from fourtex.bump_compare import bump_rows, compare_bump_scene, is_bump_scene, write_bump_report

    sc = crop(load_scene(SCENES / "bump_grid.toml"), 16)
    assert is_bump_scene(sc)
    labels = [r.label for r in bump_rows()]
    assert labels == ["average", "toksvig"] + [f"sbm k={k}" for k in (1, 2, 4, 8, 16, 32)] + ["sbm auto"]
    res = compare_bump_scene(sc, runs=1, frames=2, quick=True, scales=(2, 16), crop=8)
    by = {r.label: r for r in res.rows}
    assert res.rows[0].label == "reference" and by["reference"].rmse == 0 and by["reference"].flicker == 0
    assert by["sbm k=16"].rmse < by["average"].rmse and by["sbm k=16"].rmse < by["toksvig"].rmse
    assert [d["k"] for d in res.k_sweep] == [1, 4, 16]
    assert {d["scale"] for d in res.scale_sweep} == {2.0, 16.0}
    written = {p.name for p in write_bump_report(res, tmp_path, scene_name="bump_grid")}
    assert {"results.json", "results.md", "pareto.png", "contact_sheet.png", "error_vs_k.png",
            "error_vs_scale.png", "bump_sweeps.json", "bump_sweeps.md"} <= written
    with pytest.raises(Exception):
        compare_bump_scene(dataclasses.replace(sc, objects=(dataclasses.replace(sc.objects[0], extra={}),)))


@pytest.mark.filterwarnings("ignore::fourtex.shading.BumpSampleCapWarning")
@pytest.mark.parametrize("shape", [(1, 1), (1, 7), (5, 3), (13, 16)])
@pytest.mark.parametrize("method", S.BUMP_METHODS)
def test_tiny_and_odd_maps_to_the_horizon(tmp_path, shape, method):
    """Any map size, every method, an infinite plane reaching the horizon: finite, >= 0."""
    from PIL import Image

    rng = np.random.default_rng(sum(shape))
    px = rng.integers(0, 256, shape + (3,), dtype=np.uint8)
    px[..., 2] = np.maximum(px[..., 2], 140)
    Image.fromarray(px).save(tmp_path / "n.png")
    text = f"""
shading = "envmap"
environment = "{SCENES.parent / 'env' / 'sky.exr'}"
[camera]
position = [0, 1, 0]
look_at = [0, 0.2, -3]
size = [12, 10]
[[object]]
type = "plane"
origin = [0, 0, 0]
edge_u = [1, 0, 0]
edge_v = [0, 0, 1]
infinite = true
normal_map = "{tmp_path / 'n.png'}"
bump = "{method}"
uv_scale = 3.0
bump_max_samples = 4096
"""
    r = render(loads_scene(text, base_dir=tmp_path))
    assert np.all(np.isfinite(r.image)) and r.image.min() >= 0
    assert r.stats.misses > 0 and r.stats.hits > 0  # sky above the horizon, plane below
