"""Scene schema: parsing, defaults, path resolution and precise errors naming the key path."""


import numpy as np
import pytest

from fourtex.core.errors import FourtexError
from fourtex.io.images import write_image
from fourtex.preview.geometry import Box, Plane, Sphere
from fourtex.preview.scene import DEFAULT_FILTER, SceneError, load_scene, loads_scene, register_key, unregister_key
from helpers import SAMPLES, plane_scene


@pytest.fixture
def texdir(tmp_path):
    d = tmp_path / "tex"
    d.mkdir()
    rng = np.random.default_rng(7)
    write_image(d / "rgb.png", rng.uniform(0, 1, (8, 12, 3)))
    write_image(d / "grey.png", rng.uniform(0, 1, (5, 7, 1)))
    write_image(d / "grey.exr", rng.uniform(0, 1, (5, 7, 1)))
    (d / "garbage.png").write_bytes(b"\x89PNG\r\n\x1a\nthis is not a png at all")
    (d / "empty.png").write_bytes(b"")
    return d


BASE = plane_scene(top="sigma = 0.5\nbackground = [0.1, 0.2, 0.3]",
                   camera={"position": (0.0, 1.0, 3.0), "look_at": (0.0, 0.0, 0.0), "fov": 45.0, "size": (32, 24)},
                   origin=(-1.0, 0.0, -1.0), texture="tex/rgb.png", uv_scale=(2.0, 3.0), more="""
[[object]]
type = "box"
center = [0.0, 0.5, 0.0]
size = [1.0, 0.5, 0.25]
rotate = [0.0, 30.0, 0.0]
color = [0.5, 0.25, 1.0]

[[object]]
type = "sphere"
center = [1.0, 0.5, 0.0]
radius = 0.5
texture = "tex/rgb.png"
""")


def _write(tmp_path, text, name="scene.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_valid_scene_parses_with_defaults(tmp_path, texdir):
    sc = load_scene(_write(tmp_path, BASE))
    assert sc.sigma == 0.5 and sc.background == (0.1, 0.2, 0.3) and sc.channels == 3
    assert sc.size == (32, 24) and sc.camera.up == (0.0, 1.0, 0.0)
    plane, box, sphere = sc.objects
    assert isinstance(plane.primitive, Plane) and isinstance(box.primitive, Box)
    assert isinstance(sphere.primitive, Sphere)
    np.testing.assert_array_equal(plane.primitive.uv_scale, [2, 3])
    np.testing.assert_array_equal(box.primitive.size, [1, 0.5, 0.25])
    assert box.texture is None and box.color == (0.5, 0.25, 1.0)
    assert plane.filter == DEFAULT_FILTER and plane.texture_path == (texdir / "rgb.png").resolve()
    # The same file loads once and is shared (its pyramids are built once).
    assert plane.texture is sphere.texture
    assert plane.texture.pixels.shape == (8, 12, 3)
    assert [o.key for o in sc.objects] == ["object[0]", "object[1]", "object[2]"]


def test_paths_resolve_relative_to_the_scene_file(tmp_path, texdir, monkeypatch):
    sub = tmp_path / "scenes"
    sub.mkdir()
    p = _write(sub, BASE.replace('"tex/rgb.png"', '"../tex/rgb.png"'))
    monkeypatch.chdir(texdir)  # anywhere but the scene folder
    sc = load_scene(p)
    assert sc.objects[0].texture_path == (texdir / "rgb.png").resolve()
    assert sc.path == p


def test_grey_scene_has_one_channel(tmp_path, texdir):
    text = BASE.replace("background = [0.1, 0.2, 0.3]", "background = 0.25")
    text = text.replace('"tex/rgb.png"', '"tex/grey.png"').replace("color = [0.5, 0.25, 1.0]", "color = 0.5")
    assert load_scene(_write(tmp_path, text)).channels == 1
    # A single colour texture, tint or background makes it RGB.
    assert load_scene(_write(tmp_path, text.replace("color = 0.5", "color = [1, 1, 0.5]"))).channels == 3


def test_size_override_and_options(tmp_path, texdir):
    text = BASE.replace('uv_scale = [2.0, 3.0]', 'uv_scale = [2.0, 3.0]\nfilter = "ewa"\n'
                        '[object.options.fourier]\nfrequencies = 16\n[object.options.ewa]\nmax_anisotropy = 8')
    sc = load_scene(_write(tmp_path, text), size=(5, 3))
    assert sc.size == (5, 3) and sc.camera.camera().width == 5
    o = sc.objects[0]
    assert o.filter == "ewa"
    assert o.filter_options("fourier") == {"frequencies": 16}
    assert o.filter_options("ewa") == {"max_anisotropy": 8}
    assert o.filter_options("trilinear") == {}


def _replace(text, old, new):
    assert old in text, old
    return text.replace(old, new, 1)


# (edit applied to BASE, exact key path, a word of the reason)
BAD = [
    # unknown keys
    (lambda t: "sigmaa = 1.0\n" + t, "sigmaa", "unknown key"),
    (lambda t: _replace(t, "fov = 45.0", "fov = 45.0\nzoom = 2"), "camera.zoom", "unknown key"),
    (lambda t: _replace(t, "radius = 0.5", "radius = 0.5\nuvscale = 2"), "object[2].uvscale", "unknown key"),
    (lambda t: _replace(t, "radius = 0.5", "radius = 0.5\nedge_u = [1, 0, 0]"), "object[2].edge_u", "unknown key"),
    # wrong types
    (lambda t: _replace(t, "sigma = 0.5", 'sigma = "wide"'), "sigma", "expected a number"),
    (lambda t: _replace(t, "sigma = 0.5", "sigma = true"), "sigma", "expected a number"),
    (lambda t: _replace(t, "size = [32, 24]", "size = [32.0, 24]"), "camera.size", "integers"),
    (lambda t: _replace(t, "size = [32, 24]", "size = 32"), "camera.size", "integers"),
    (lambda t: _replace(t, "position = [0.0, 1.0, 3.0]", "position = [0.0, 1.0]"), "camera.position", "3 numbers"),
    (lambda t: _replace(t, "uv_scale = [2.0, 3.0]", 'uv_scale = "big"'), "object[0].uv_scale", "expected a number"),
    (lambda t: _replace(t, 'texture = "tex/rgb.png"', "texture = 3"), "object[0].texture", "file path"),
    (lambda t: _replace(t, "radius = 0.5", "radius = [0.5]"), "object[2].radius", "expected a number"),
    (lambda t: _replace(t, 'type = "plane"', 'type = "plane"\ninfinite = 1'), "object[0].infinite", "true or false"),
    (lambda t: _replace(t, "color = [0.5, 0.25, 1.0]", "color = [0.5, 0.25]"), "object[1].color", "[r, g, b]"),
    (lambda t: t[:t.index("[camera]")] + "camera = 3\n" + t[t.index("[[object]]"):], "camera",
     "expected a table"),
    (lambda t: _replace(t, 'type = "box"', 'type = "cone"'), "object[1].type", "unknown object type"),
    (lambda t: _replace(t, 'type = "box"\n', ''), "object[1].type", "missing"),
    # out of range
    (lambda t: _replace(t, "fov = 45.0", "fov = 0.0"), "camera.fov", "> 0"),
    (lambda t: _replace(t, "fov = 45.0", "fov = -10"), "camera.fov", "> 0"),
    (lambda t: _replace(t, "fov = 45.0", "fov = 180"), "camera.fov", "< 180"),
    (lambda t: _replace(t, "fov = 45.0", "fov = 720.0"), "camera.fov", "< 180"),
    (lambda t: _replace(t, "fov = 45.0", "fov = nan"), "camera.fov", "finite"),
    (lambda t: _replace(t, "size = [32, 24]", "size = [0, 24]"), "camera.size", "at least 1x1"),
    (lambda t: _replace(t, "size = [32, 24]", "size = [32, -1]"), "camera.size", "at least 1x1"),
    (lambda t: _replace(t, "size = [32, 24]", "size = [100000, 2]"), "camera.size", "at most"),
    (lambda t: _replace(t, "sigma = 0.5", "sigma = 0.0"), "sigma", ">= 0.01"),
    (lambda t: _replace(t, "sigma = 0.5", "sigma = -0.5"), "sigma", ">= 0.01"),
    (lambda t: _replace(t, "sigma = 0.5", "sigma = 16.5"), "sigma", "<= 16"),
    (lambda t: _replace(t, "sigma = 0.5", "sigma = inf"), "sigma", "finite"),
    (lambda t: _replace(t, "radius = 0.5", "radius = 0.0"), "object[2].radius", "> 0"),
    (lambda t: _replace(t, "size = [1.0, 0.5, 0.25]", "size = [1.0, -0.5, 0.25]"), "object[1].size", "> 0"),
    (lambda t: _replace(t, "uv_scale = [2.0, 3.0]", "uv_scale = [2.0, 0.0]"), "object[0].uv_scale", "non-zero"),
    (lambda t: _replace(t, "background = [0.1, 0.2, 0.3]", "background = [0.1, -0.2, 0.3]"), "background", ">= 0"),
    (lambda t: _replace(t, "edge_v = [0.0, 0.0, 2.0]", "edge_v = [4.0, 0.0, 0.0]"), "object[0].edge_v", "parallel"),
    (lambda t: _replace(t, "edge_u = [2.0, 0.0, 0.0]", "edge_u = [0.0, 0.0, 0.0]"), "object[0].edge_u", "non-zero"),
    (lambda t: _replace(t, "look_at = [0.0, 0.0, 0.0]", "look_at = [0.0, 1.0, 3.0]"), "camera.look_at", "differ"),
    (lambda t: _replace(t, "fov = 45.0", "fov = 45.0\nup = [0.0, -1.0, -3.0]"), "camera.up", "parallel"),
    (lambda t: _replace(t, 'texture = "tex/rgb.png"', 'texture = "tex/rgb.png"\ncolorspace = "xyz"'),
     "object[0].colorspace", "auto"),
    (lambda t: _replace(t, "uv_scale = [2.0, 3.0]", "uv_scale = [2.0, 3.0]\noptions = 3"),
     "object[0].options", "table"),
    # missing / unreadable textures
    (lambda t: _replace(t, '"tex/rgb.png"', '"tex/nope.png"'), "object[0].texture", "not found"),
    (lambda t: _replace(t, '"tex/rgb.png"', '"tex"'), "object[0].texture", "not a file"),
    (lambda t: _replace(t, '"tex/rgb.png"', '"tex/garbage.png"'), "object[0].texture", "cannot read"),
    (lambda t: _replace(t, '"tex/rgb.png"', '"tex/empty.png"'), "object[0].texture", "cannot read"),
    # missing required keys
    (lambda t: _replace(t, "look_at = [0.0, 0.0, 0.0]\n", ""), "camera.look_at", "missing"),
    (lambda t: _replace(t, "radius = 0.5\n", "").replace("center = [1.0, 0.5, 0.0]\n", ""),
     "object[2].center", "missing"),
    (lambda t: t[t.index("[[object]]"):], "camera", "missing"),
]


@pytest.mark.parametrize("edit,key,reason", BAD, ids=[f"{k}:{r}" for _, k, r in BAD])
def test_bad_scene_names_key_and_reason(tmp_path, texdir, edit, key, reason):
    p = _write(tmp_path, edit(BASE))
    with pytest.raises(SceneError) as info:
        load_scene(p)
    e = info.value
    assert isinstance(e, FourtexError)
    assert e.key == key
    assert reason in e.reason
    msg = str(e)
    assert msg.startswith(f"{p}: {key}: ") and reason in msg


def test_toml_syntax_error_and_missing_scene_file(tmp_path):
    with pytest.raises(SceneError, match="TOML syntax error"):
        load_scene(_write(tmp_path, "sigma = = 1"))
    with pytest.raises(SceneError, match="scene file not found"):
        load_scene(tmp_path / "absent.toml")


def test_object_must_be_an_array_of_tables(tmp_path, texdir):
    with pytest.raises(SceneError) as info:
        loads_scene("object = 3\n[camera]\nposition=[0,0,1]\nlook_at=[0,0,0]", base_dir=tmp_path)
    assert info.value.key == "object"


def test_unknown_filter_names_are_rejected_when_registry_exists(tmp_path, texdir):
    import fourtex.sampling.filters as F

    if not getattr(F, "FILTERS", None):
        pytest.skip("filter registry not available")
    text = _replace(BASE, "uv_scale = [2.0, 3.0]", 'uv_scale = [2.0, 3.0]\nfilter = "nonesuch"')
    with pytest.raises(SceneError) as info:
        load_scene(_write(tmp_path, text))
    assert info.value.key == "object[0].filter" and "unknown filter" in info.value.reason
    text = _replace(BASE, "uv_scale = [2.0, 3.0]", "uv_scale = [2.0, 3.0]\n[object.options.nonesuch]\nx = 1")
    with pytest.raises(SceneError) as info:
        load_scene(_write(tmp_path, text))
    assert info.value.key == "object[0].options.nonesuch"


def test_registered_extension_keys(tmp_path, texdir):
    def parse_mock(value, key, ctx):
        return ctx.resolve(value, key)

    text = _replace(BASE, "radius = 0.5", 'radius = 0.5\nmock_normal_map = "tex/grey.png"')
    with pytest.raises(SceneError) as info:
        load_scene(_write(tmp_path, text))
    assert info.value.key == "object[2].mock_normal_map"
    register_key("object", "mock_normal_map", parse_mock)
    try:
        sc = load_scene(_write(tmp_path, text))
        assert sc.objects[2].extra["mock_normal_map"] == (texdir / "grey.png").resolve()
        assert "mock_normal_map" not in sc.objects[0].extra
        bad = _replace(BASE, "radius = 0.5", 'radius = 0.5\nmock_normal_map = "tex/missing.png"')
        with pytest.raises(SceneError) as info:
            load_scene(_write(tmp_path, bad))
        assert info.value.key == "object[2].mock_normal_map" and "not found" in info.value.reason
    finally:
        unregister_key("object", "mock_normal_map")
    with pytest.raises(SceneError):
        load_scene(_write(tmp_path, text))


@pytest.mark.parametrize("name", ["slope", "cube", "stripes", "tiled", "zoneplate", "sphere"])
def test_sample_scenes_load(name):
    sc = load_scene(SAMPLES / "scenes" / f"{name}.toml")
    assert sc.size == (512, 512)
    assert all(o.texture is not None for o in sc.objects)
    if name == "zoneplate":
        assert sc.channels == 1
    small = sc.with_size((16, 8))
    assert small.size == (16, 8) and sc.size == (512, 512)


@pytest.mark.parametrize("K", [1, 0])
def test_bundle_texture(tmp_path, texdir, K):
    from fourtex.formats.bundle import write_bundle
    from fourtex.io.images import read_image
    from fourtex.preprocess.pipeline import preprocess_image

    src = texdir / "rgb.png"
    pixels = read_image(src).pixels
    result = preprocess_image(pixels, fourier_from_level=K, frequencies=4)
    write_bundle(result, tmp_path / "rgb.ftex", source={"path": str(src), "colorspace": "auto"})
    sc = load_scene(_write(tmp_path, BASE.replace('"tex/rgb.png"', '"rgb.ftex"')))
    tex = sc.objects[0].texture
    assert tex.bundle is not None and tex.bundle.params.fourier_from_level == K
    assert tex.fourier() is tex.bundle
    # Level-0 texels are the original texture (from the bundle's full-band level 0 when
    # K >= 1, stored as float32; from the source image when K = 0 made level 0 harsh).
    np.testing.assert_allclose(tex.pixels, pixels, rtol=1e-6, atol=1e-7)
    with pytest.raises(SceneError) as info:
        load_scene(_write(tmp_path, BASE.replace('"tex/rgb.png"', '"missing.ftex"')))
    assert info.value.key == "object[0].texture" and "not found" in info.value.reason
    (tmp_path / "broken.ftex").mkdir()
    with pytest.raises(SceneError) as info:
        load_scene(_write(tmp_path, BASE.replace('"tex/rgb.png"', '"broken.ftex"')))
    assert info.value.key == "object[0].texture" and "cannot read" in info.value.reason
