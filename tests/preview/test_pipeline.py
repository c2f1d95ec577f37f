"""Stage pipeline, render API (lookups, compose, pan, exact rays) and the render-preview command."""


import numpy as np
import pytest
from click.testing import CliRunner

from fourtex.cli.render import render_preview
from fourtex.io.colour import linear_to_srgb
from fourtex.io.images import read_image, write_image
from fourtex.preview.geometry import trace
from fourtex.preview.pipeline import (
    build_pipeline,
    pan_shift,
    register_stage,
    registered_stages,
    render,
    render_pan,
    trace_scene,
    unregister_stage,
)
from fourtex.preview.scene import SceneError, load_scene, loads_scene, register_key, unregister_key
from fourtex.sampling.filters import FILTERS
from helpers import GROUND_PLANE, SAMPLES, plane_object


def bilinear(texture, s, t, J, *, sigma=0.5, precision="float64", **options):
    """Stand-in filter: periodic bilinear on level 0 (footprint ignored)."""
    T = texture.pixels
    H, W, _ = T.shape
    u = np.mod(np.asarray(s) * W - 0.5, W)
    v = np.mod(np.asarray(t) * H - 0.5, H)
    x0 = np.floor(u).astype(np.int64)
    y0 = np.floor(v).astype(np.int64)
    fx, fy = (u - x0)[:, None], (v - y0)[:, None]
    x0, y0 = x0 % W, y0 % H
    x1, y1 = (x0 + 1) % W, (y0 + 1) % H
    return (T[y0, x0] * (1 - fx) * (1 - fy) + T[y0, x1] * fx * (1 - fy)
            + T[y1, x0] * (1 - fx) * fy + T[y1, x1] * fx * fy)


class Recorder:
    """A filter that records its calls and returns a constant colour."""

    __name__ = "recorder"

    def __init__(self):
        self.calls = []

    def __call__(self, texture, s, t, J, *, sigma, precision, **options):
        self.calls.append(dict(n=len(s), sigma=sigma, precision=precision, options=options))
        return np.full((len(s), texture.channels), 0.5)


def _scene_text(objects, *, size=(32, 32), background="[0.1, 0.2, 0.3]", camera=None):
    cam = camera or 'position = [0.0, 1.0, 0.0]\nlook_at = [0.0, 1.0, -1.0]\nfov = 60.0'
    return f"sigma = 0.5\nbackground = {background}\n[camera]\n{cam}\nsize = [{size[0]}, {size[1]}]\n" + objects


GROUND = plane_object(**GROUND_PLANE, texture="TEX")

FLAT_BOX = """
[[object]]
type = "box"
center = [0.0, 1.0, -4.0]
size = 1.0
color = [0.9, 0.5, 0.25]
"""


@pytest.fixture
def tex(tmp_path):
    rng = np.random.default_rng(3)
    p = tmp_path / "noise.png"
    write_image(p, rng.uniform(0, 1, (12, 20, 3)))  # non-square: catches W/H mix-ups
    return p


def _scene(tmp_path, tex, objects, **kw):
    return loads_scene(_scene_text(objects.replace("TEX", str(tex)), **kw), base_dir=tmp_path)


# ---------------------------------------------------------------- image and invalid pixels


@pytest.mark.parametrize("size", [(32, 31), (9, 1), (1, 1), (7, 5)])
def test_horizon_pixels_invalid_counted_background_no_nan(tmp_path, tex, size):
    sc = _scene(tmp_path, tex, GROUND, size=size)
    r = render(sc, filter=bilinear)
    W, H = size
    img = r.image
    assert img.shape == (H, W, 3) and np.isfinite(img).all()
    bg = np.array([0.1, 0.2, 0.3])
    # Odd height, horizontal view: the middle row is exactly parallel to the ground.
    mid = H // 2
    assert r.stats.invalid == W and r.stats.invalid_by_object == {0: W}
    assert (~r.valid[mid]).all() and (r.obj[mid] == 0).all()
    np.testing.assert_array_equal(img[: mid + 1], np.broadcast_to(bg, img[: mid + 1].shape))
    assert r.stats.misses == mid * W and r.stats.hits == W * H - mid * W
    assert np.isnan(r.J[mid]).all() and np.isfinite(r.J[mid + 1:]).all()


def test_constant_texture_and_tint_exact(tmp_path):
    p = tmp_path / "c.exr"
    write_image(p, np.full((4, 6, 3), [0.25, 0.5, 0.75]))
    objs = GROUND.replace("TEX", str(p)) + "color = [2.0, 1.0, 0.5]\n" + FLAT_BOX
    sc = loads_scene(_scene_text(objs, size=(24, 16)), base_dir=tmp_path)
    r = render(sc, filter=bilinear)
    ground = r.valid & (r.obj == 0)
    box = r.valid & (r.obj == 1)
    assert ground.sum() > 50 and box.sum() > 3
    np.testing.assert_allclose(r.image[ground], np.broadcast_to([0.5, 0.5, 0.375], (ground.sum(), 3)), rtol=1e-6)
    np.testing.assert_array_equal(r.image[box], np.broadcast_to([0.9, 0.5, 0.25], (box.sum(), 3)))
    np.testing.assert_array_equal(r.image[~r.valid], np.broadcast_to([0.1, 0.2, 0.3], ((~r.valid).sum(), 3)))


@pytest.mark.parametrize("colour", [(0.8,), (0.8, 0.4, 0.2)])
def test_alpha_composites_over_background(tmp_path, colour):
    # Grey+alpha or RGBA texture in float (linear, associated alpha): colour c*a, coverage a.
    a = 0.25
    c = np.asarray(colour)
    p = tmp_path / "ca.exr"
    write_image(p, np.broadcast_to(np.append(c * a, a), (4, 4, c.size + 1)))
    bg = "0.5" if c.size == 1 else "[0.5, 0.25, 0.125]"
    sc = loads_scene(_scene_text(GROUND.replace("TEX", str(p)), size=(8, 9), background=bg),
                     base_dir=tmp_path)
    assert sc.channels == c.size
    r = render(sc, filter=bilinear)
    assert r.image.shape == (9, 8, c.size)
    bgv = sc.background_color()
    m = r.valid
    np.testing.assert_allclose(r.image[m], np.broadcast_to(c * a + (1 - a) * bgv, (m.sum(), c.size)), rtol=1e-6)
    np.testing.assert_array_equal(r.image[~m], np.broadcast_to(bgv, ((~m).sum(), c.size)))


def test_filter_nonfinite_output_is_background_and_counted(tmp_path, tex):
    sc = _scene(tmp_path, tex, GROUND, size=(8, 8))

    def broken(texture, s, t, J, **kw):
        out = np.full((len(s), texture.channels), 0.5)
        out[::2] = np.nan
        return out

    with pytest.warns(RuntimeWarning, match="non-finite"):
        r = render(sc, filter=broken)
    assert np.isfinite(r.image).all()
    assert r.stats.filter_nonfinite == (len(r.lookups[0]) + 1) // 2


# ---------------------------------------------------------------- stages


def test_stage_list_contains_only_what_the_scene_asks_for(tmp_path, tex):
    textured = _scene(tmp_path, tex, GROUND)
    flat = _scene(tmp_path, tex, FLAT_BOX)
    both = _scene(tmp_path, tex, GROUND + FLAT_BOX)
    empty = _scene(tmp_path, tex, "")
    names = lambda sc: [s.name for s in build_pipeline(sc)]  # noqa: E731
    assert names(textured) == ["geometry", "texture", "composite"]
    assert names(flat) == ["geometry", "flat", "composite"]
    assert names(both) == ["geometry", "texture", "flat", "composite"]
    assert names(empty) == ["geometry", "composite"]
    r = render(flat, filter=bilinear)
    assert r.stats.stage_names == ["geometry", "flat", "composite"]
    assert all(sec >= 0 for _, sec in r.stats.stages)
    r = render(empty)
    np.testing.assert_array_equal(r.image, np.broadcast_to([0.1, 0.2, 0.3], r.image.shape))


def test_later_stages_slot_in_via_registry(tmp_path, tex):
    # What a later effect does (as bump shading does): register its scene key and its stage.
    runs = []

    class Bump:
        name = "mock_bump"
        order = 30.0

        def applies(self, scene):
            return any("mock_normal_map" in o.extra for o in scene.objects)

        def run(self, ctx):
            runs.append(ctx.hits.obj.copy())
            ctx.color *= 0.5  # darken: proves it ran between texture and composite

    register_key("object", "mock_normal_map", lambda v, k, ctx: ctx.resolve(v, k))
    register_stage(Bump())
    try:
        with pytest.raises(ValueError):
            register_stage(Bump())
        plain = _scene(tmp_path, tex, GROUND, size=(8, 8))
        bumped = _scene(tmp_path, tex, GROUND + f'mock_normal_map = "{tex}"\n', size=(8, 8))
        assert [s.name for s in build_pipeline(plain)] == ["geometry", "texture", "composite"]
        assert [s.name for s in build_pipeline(bumped)] == ["geometry", "texture", "mock_bump", "composite"]
        r0 = render(plain, filter=bilinear)
        assert runs == []
        r1 = render(bumped, filter=bilinear)
        assert len(runs) == 1 and r1.stats.stage_names == ["geometry", "texture", "mock_bump", "composite"]
        m = r0.valid
        np.testing.assert_allclose(r1.image[m], 0.5 * r0.image[m], rtol=1e-12)
        assert "mock_bump" in r1.stats.format()
    finally:
        unregister_stage("mock_bump")
        unregister_key("object", "mock_normal_map")
    assert "mock_bump" not in [s.name for s in registered_stages()]


# ---------------------------------------------------------------- filters, options, lookups


def test_filter_override_and_options(tmp_path, tex):
    objs = GROUND + '[object.options.fourier]\nfrequencies = 16\n'
    sc = _scene(tmp_path, tex, objs, size=(8, 8))
    rec = Recorder()
    render(sc, filter=rec, options={"recorder": {"j": 2}}, precision="float32", chunk=7)
    n = len(trace_scene(sc).lookups[0])
    assert sum(c["n"] for c in rec.calls) == n and max(c["n"] for c in rec.calls) <= 7
    # A callable override gets only the override options, never another filter's.
    assert all(c["options"] == {"j": 2} and c["precision"] == "float32" and c["sigma"] == 0.5
               for c in rec.calls)
    with pytest.raises(ValueError):
        render(sc, filter=rec, precision="float16")


def test_lookups_match_geometry_and_compose_reproduces_image(tmp_path, tex):
    sc = _scene(tmp_path, tex, GROUND + FLAT_BOX, size=(20, 14))
    r = render(sc, filter=bilinear)
    cam = r.camera
    hits = trace(cam, sc.primitives, *cam.pixel_centers())
    (lk,) = r.lookups
    assert lk.object == 0
    np.testing.assert_array_equal(lk.index, np.flatnonzero(hits.valid & (hits.obj == 0)))
    np.testing.assert_array_equal(np.stack([lk.s, lk.t], -1), hits.st[lk.index])
    tex0 = sc.objects[0].texture
    np.testing.assert_array_equal(lk.J[:, 0], hits.dst[lk.index, 0] * tex0.width)
    np.testing.assert_array_equal(lk.J[:, 1], hits.dst[lk.index, 1] * tex0.height)
    np.testing.assert_array_equal(r.J.reshape(-1, 2, 2)[lk.index], lk.J)
    # A peer evaluating the same lookups rebuilds the same image.
    again = r.compose({0: bilinear(tex0, lk.s, lk.t, lk.J)})
    np.testing.assert_array_equal(again, r.image)
    t = trace_scene(sc)
    assert t.image is None and t.stats.stage_names == ["geometry"]
    np.testing.assert_array_equal(t.compose({0: bilinear(tex0, lk.s, lk.t, lk.J)}), r.image)
    with pytest.raises(ValueError):
        r.compose({0: np.zeros((len(lk), 1))})


def test_jacobian_in_texels_scales_with_texture_size(tmp_path):
    rng = np.random.default_rng(0)
    write_image(tmp_path / "a.png", rng.uniform(0, 1, (8, 16, 3)))
    write_image(tmp_path / "b.png", rng.uniform(0, 1, (24, 48, 3)))
    J = []
    for name in ("a.png", "b.png"):
        sc = _scene(tmp_path, tmp_path / name, GROUND, size=(10, 10))
        J.append(trace_scene(sc).lookups[0].J)
    np.testing.assert_allclose(J[1], 3 * J[0], rtol=1e-15)


def test_pan_shift_and_render_pan(tmp_path, tex):
    assert pan_shift(0, 4) == (0.0, 0.0)
    assert pan_shift(3, 4, (1.0, 0.5)) == (0.75, 0.375)
    with pytest.raises(ValueError):
        pan_shift(4, 4)
    sc = _scene(tmp_path, tex, GROUND, size=(12, 10))
    frames = list(render_pan(sc, 3, direction=(0.5, 1.0), filter=bilinear))
    assert len(frames) == 3
    r0 = trace_scene(sc)
    X, Y = r0.camera.pixel_centers()
    for f, fr in enumerate(frames):
        dx, dy = pan_shift(f, 3, (0.5, 1.0))
        # A shift samples the unshifted camera at shifted pixel positions.
        h = trace(r0.camera, sc.primitives, X + dx, Y + dy)
        np.testing.assert_allclose(fr.st.reshape(-1, 2)[h.valid], h.st[h.valid], rtol=1e-14)
    assert not np.array_equal(frames[0].image, frames[2].image)


def test_exact_uv_hooks_agree_with_the_render(tmp_path, tex):
    sc = _scene(tmp_path, tex, GROUND, size=(16, 16))
    r = trace_scene(sc, shift=(0.25, 0.125))
    (lk,) = r.lookups
    rows = np.arange(0, len(lk), 5)
    zero = np.zeros((rows.size, 1))
    s, t = lk.exact_rows(rows, zero, zero)
    np.testing.assert_allclose(s[:, 0], lk.s[rows], rtol=1e-13)
    np.testing.assert_allclose(t[:, 0], lk.t[rows], rtol=1e-13)
    fn = r.exact_uv(0)
    dx = np.full((rows.size, 1), 1e-4)
    s2, t2 = fn(lk.pixel_xy[rows], np.stack([dx, zero], -1))
    W = sc.objects[0].texture.width
    np.testing.assert_allclose((s2[:, 0] - lk.s[rows]) * W / 1e-4, lk.J[rows, 0, 0], rtol=1e-4)


# ---------------------------------------------------------------- CLI


def _flat_scene_file(tmp_path, extra="", size=(12, 10)):
    p = tmp_path / "flat.toml"
    p.write_text(_scene_text(FLAT_BOX + extra, size=size))
    return p


def test_cli_writes_png_and_exr(tmp_path):
    scene = _flat_scene_file(tmp_path)
    runner = CliRunner()
    res = runner.invoke(render_preview, [str(scene), "-o", str(tmp_path / "out.exr"), "--stats"])
    assert res.exit_code == 0, res.output
    assert "geometry" in res.output and "flat" in res.output and "invalid: 0" in res.output
    exr = read_image(tmp_path / "out.exr").pixels
    r = render(load_scene(scene))
    np.testing.assert_allclose(exr, r.image, rtol=1e-6)  # float32 linear
    res = runner.invoke(render_preview, [str(scene), "-o", str(tmp_path / "out.png"), "--size", "6x5"])
    assert res.exit_code == 0, res.output
    png = read_image(tmp_path / "out.png", colorspace="linear").pixels  # raw sRGB codes / 255
    assert png.shape == (5, 6, 3)
    small = render(load_scene(scene, size=(6, 5))).image
    np.testing.assert_allclose(png, np.round(linear_to_srgb(small) * 255) / 255, atol=1e-12)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["flat.toml", "out.exr", "out.png"]


@pytest.mark.parametrize("args,edit", [
    ([], "fov = 60.0|fov = 0.0"),
    ([], "size = [12, 10]|size = [0, 10]"),
    ([], "sigma = 0.5|sigma = -1.0"),
    ([], "color = [0.9, 0.5, 0.25]|colour = 1.0"),
    ([], "color = [0.9, 0.5, 0.25]|texture = \"missing.png\""),
    (["--size", "12by10"], None),
    (["--size", "0x10"], None),
    (["--precision", "float16"], None),
    (["--frequencies", "-1"], None),
    (["--filter", "nonesuch"], None),
    (["-o", "OUT.jpg2"], None),
])
def test_cli_exit_2_on_bad_scene_or_usage(tmp_path, args, edit):
    scene = _flat_scene_file(tmp_path)
    if edit:
        old, new = edit.split("|")
        scene.write_text(scene.read_text().replace(old, new))
    out = tmp_path / "out.png"
    out.write_bytes(b"previous")
    argv = [str(scene)] + (["-o", str(out)] if "-o" not in args else []) + args
    argv = [str(tmp_path / "OUT.jpg2") if a == "OUT.jpg2" else a for a in argv]
    if args == ["--filter", "nonesuch"]:
        import fourtex.sampling.filters as F

        if not getattr(F, "FILTERS", None):
            pytest.skip("filter registry not available")
    res = CliRunner().invoke(render_preview, argv)
    assert res.exit_code == 2, res.output
    assert out.read_bytes() == b"previous"  # untouched
    if edit:
        assert "camera.fov" in res.output or "camera.size" in res.output or "sigma" in res.output \
            or "object[0]" in res.output


def test_cli_missing_scene_exit_2_and_unwritable_output_exit_2_before_rendering(tmp_path):
    res = CliRunner().invoke(render_preview, [str(tmp_path / "nope.toml"), "-o", str(tmp_path / "o.png")])
    assert res.exit_code == 2 and "not found" in res.output
    scene = _flat_scene_file(tmp_path)
    (tmp_path / "file").write_text("x")
    # An output that cannot be written is a usage error found up front (issue 14), not a failed render.
    res = CliRunner().invoke(render_preview, [str(scene), "-o", str(tmp_path / "file" / "o.png")])
    assert res.exit_code == 2 and "is not a folder" in res.output, res.output
    assert (tmp_path / "file").read_text() == "x"


def test_cli_filter_and_frequencies_reach_the_filter(tmp_path, tex):
    seen = []

    def spy(name):
        def fake(texture, s, t, J, *, sigma, precision, **options):
            seen.append((name, dict(options), precision))
            return np.zeros((len(s), texture.channels))
        return fake

    originals = {n: FILTERS.get(n) for n in ("fourier", "trilinear")}
    for n in originals:
        FILTERS.register(n, spy(n), replace=True)
    try:
        p = tmp_path / "s.toml"
        p.write_text(_scene_text(GROUND.replace("TEX", str(tex)) + '[object.options.trilinear]\nq = 1\n',
                                 size=(6, 6)))
        out = str(tmp_path / "o.exr")
        res = CliRunner().invoke(render_preview, [str(p), "-o", out, "--frequencies", "9", "--precision", "float32"])
        assert res.exit_code == 0, res.output
        assert seen and all(f == "fourier" and o == {"frequencies": 9} and pr == "float32" for f, o, pr in seen)
        seen.clear()
        res = CliRunner().invoke(render_preview, [str(p), "-o", out, "--filter", "trilinear", "--frequencies", "9"])
        assert res.exit_code == 0, res.output
        assert seen and all(f == "trilinear" and o == {"q": 1} for f, o, _ in seen)
    finally:
        for n, fn in originals.items():
            FILTERS.register(n, fn, replace=True)


# ---------------------------------------------------------------- sample scenes with real filters


@pytest.mark.parametrize("name", ["slope", "cube", "stripes", "tiled", "zoneplate", "sphere"])
def test_sample_scenes_render_small(name):
    filt = "point" if "point" in FILTERS else bilinear
    sc = load_scene(SAMPLES / "scenes" / f"{name}.toml", size=(24, 24))
    r = render(sc, filter=filt)
    assert np.isfinite(r.image).all()
    assert r.stats.hits > 0
    if name == "tiled":
        assert np.nanmax(r.st[..., 0]) > 1e6 and np.nanmax(r.st[..., 1]) > 0.9e6


@pytest.mark.filterwarnings("ignore:reference.*cap")  # near-horizon pixels hit the sample cap
def test_reference_exact_rays_through_the_renderer(tmp_path, tex):
    if "reference" not in FILTERS:
        pytest.skip("reference filter not available")
    # Fronto-parallel plane: the screen-to-texture map is affine, so exact rays and
    # the Jacobian give the same samples; the chunk offset of ray_uv must be right.
    front = plane_object(origin=(-4.0, 5.0, -3.0), edge_u=(8.0, 0.0, 0.0), edge_v=(0.0, -8.0, 0.0), texture="TEX",
                         uv_scale=3.0)
    cam = 'position = [0.0, 1.0, 2.0]\nlook_at = [0.0, 1.0, -1.0]\nfov = 60.0'
    sc = _scene(tmp_path, tex, front, size=(9, 8), camera=cam)
    affine = render(sc, filter="reference").image
    exact = render(sc, filter="reference", options={"reference": {"exact": True}}, chunk=5).image
    np.testing.assert_allclose(exact, affine, rtol=1e-9, atol=1e-12)
    # Receding plane: exact rays differ from the affine map, chunking does not matter.
    sc = _scene(tmp_path, tex, GROUND, size=(8, 8))
    e1 = render(sc, filter="reference", options={"reference": {"exact": True}}, chunk=3).image
    e2 = render(sc, filter="reference", options={"reference": {"exact": True}}).image
    a = render(sc, filter="reference").image
    np.testing.assert_array_equal(e1, e2)
    assert np.isfinite(e1).all() and np.abs(e1 - a).max() > 1e-6


def test_bad_filter_options_are_scene_errors_naming_the_key(tmp_path, tex):
    if "trilinear" not in FILTERS:
        pytest.skip("trilinear filter not available")
    # Options are parsed through the filter's options class when the scene loads: the
    # error names the option's own key, before any work.
    ground = GROUND.replace("TEX", str(tex))
    text = _scene_text(ground + 'filter = "trilinear"\n[object.options.trilinear]\nbogus = 1\n', size=(6, 6))
    with pytest.raises(SceneError) as info:
        loads_scene(text, base_dir=tmp_path)
    assert info.value.key == "object[0].options.trilinear.bogus" and "bogus" in info.value.reason
    bounded = _scene_text(ground + 'filter = "ewa"\n[object.options.ewa]\nradius = 1e6\n', size=(6, 6))
    with pytest.raises(SceneError) as info:
        loads_scene(bounded, base_dir=tmp_path)
    assert info.value.key == "object[0].options.ewa.radius" and "radius" in info.value.reason
    # Valid options of one filter are not passed when another filter is chosen.
    sc = loads_scene(_scene_text(ground + 'filter = "ewa"\n[object.options.ewa]\nradius = 2.0\n', size=(6, 6)),
                     base_dir=tmp_path)
    assert np.isfinite(render(sc, filter="point").image).all()
    p = tmp_path / "bad.toml"
    p.write_text(text)
    res = CliRunner().invoke(render_preview, [str(p), "-o", str(tmp_path / "o.png")])
    assert res.exit_code == 2 and "object[0].options.trilinear.bogus" in res.output
