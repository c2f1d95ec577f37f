"""The depth-of-field stage: scene keys, pinhole equality, energy, hard cases, determinism, accuracy against the
reference, effects combined."""

import dataclasses

import numpy as np
import pytest
from click.testing import CliRunner

import fourtex._kernels.threads as threads
from fourtex.analysis.metrics import rmse
from fourtex.cli.render import render_preview
from fourtex.preview.dof.coc import Lens
from fourtex.preview.dof.layers import see_through_mask
from fourtex.preview.pipeline import render
from fourtex.preview.scene import SceneError, load_scene, loads_scene
from helpers import SAMPLES, plane_object

SCENES = SAMPLES / "scenes"
TEX = (SAMPLES / "textures").as_posix()


def with_cam(scene, **keys):
    return dataclasses.replace(scene, camera=dataclasses.replace(scene.camera, extra={**scene.camera.extra, **keys}))


def _scene(objects, *, lens="", size=(48, 48), background="0.0", fov=90.0, look="[0.0, 0.0, -1.0]",
           position="[0.0, 0.0, 0.0]", extra_top=""):
    return loads_scene(f"""
background = {background}
{extra_top}
[camera]
position = {position}
look_at = {look}
fov = {fov}
size = [{size[0]}, {size[1]}]
{lens}
{objects}""", base_dir=SCENES)


def _vec(a):
    return "[" + ", ".join(repr(float(x)) for x in a) + "]"


def _square(z, half, color="1000.0", more=""):
    """A fronto-parallel square centred on the view axis at depth z (camera at the origin looking -z)."""
    return f"""
[[object]]
type = "plane"
origin = [{-half}, {half}, {-z}]
edge_u = [{2 * half}, 0.0, 0.0]
edge_v = [0.0, {-2 * half}, 0.0]
color = {color}
{more}"""


#: A 6x6 brick wall at depth 6 facing the camera.
WALL_KEYS = {"name": "wall", "origin": (-3.0, 3.0, -6.0), "edge_u": (6.0, 0.0, 0.0), "edge_v": (0.0, -6.0, 0.0),
             "texture": f"{TEX}/brick.png", "filter": "ewa"}
WALL = plane_object(**WALL_KEYS)

BAR = """
[[object]]
type = "box"
name = "bar"
center = [0.0, 0.0, -1.0]
size = [0.04, 3.0, 0.04]
color = [0.0, 0.0, 0.0]
"""


# --------------------------------------------------------------------------- keys


@pytest.mark.parametrize("line, key", [
    ("aperture = -0.1", "camera.aperture"),
    ("aperture = 0.1\nfocus_distance = 0.0", "camera.focus_distance"),
    ("aperture = 0.1\nfocus_distance = -2.0", "camera.focus_distance"),
    ("aperture = 0.1", "camera.focus_distance"),
    ("aperture = 0.1\nfocus_distance = 2.0\ndof = \"bokeh\"", "camera.dof"),
    ("aperture = 0.1\nfocus_distance = 2.0\ndof_layers = 0", "camera.dof_layers"),
    ("aperture = 0.1\nfocus_distance = 2.0\ndof_layers = 17", "camera.dof_layers"),
    ("aperture = 0.1\nfocus_distance = 2.0\ndof_layers = 2.5", "camera.dof_layers"),
    ("aperture = 0.1\nfocus_distance = 2.0\ndof_samples = 1", "camera.dof_samples"),
    ("aperture = 0.1\nfocus_distance = 2.0\ndof_seed = -1", "camera.dof_seed"),
    ("aperture = 0.1\nfocus_distance = 2.0\ndof_order = \"random\"", "camera.dof_order"),
    ("aperture = \"wide\"", "camera.aperture"),
])
def test_bad_lens_keys_exit_2_naming_the_key(tmp_path, line, key):
    path = tmp_path / "bad.toml"
    path.write_text(f"[camera]\nposition = [0.0, 0.0, 0.0]\nlook_at = [0.0, 0.0, -1.0]\nsize = [8, 8]\n{line}\n"
                    + _square(2.0, 0.5, "0.5"))
    res = CliRunner().invoke(render_preview, [str(path), "-o", str(tmp_path / "out.png")])
    assert res.exit_code == 2, res.output
    assert key in res.output


def test_stats_list_the_dof_stage_only_with_an_aperture(tmp_path):
    for aperture, listed in (("", False), ("aperture = 0.0\nfocus_distance = 3.0", False),
                             ("aperture = 0.05\nfocus_distance = 3.0", True)):
        path = tmp_path / "s.toml"
        path.write_text(f"[camera]\nposition = [0.0, 0.0, 0.0]\nlook_at = [0.0, 0.0, -1.0]\nsize = [8, 8]\n"
                        f"{aperture}\n" + _square(2.0, 0.5, "0.5"))
        res = CliRunner().invoke(render_preview, [str(path), "-o", str(tmp_path / "o.exr"), "--stats"])
        assert res.exit_code == 0, res.output
        assert (" dof " in res.output) == listed, res.output


# --------------------------------------------------------------------------- pinhole equality


def test_aperture_zero_is_the_pinhole_render_bit_for_bit():
    sc = load_scene(SCENES / "dof_fence.toml", size=(40, 32))
    pin = render(with_cam(sc, aperture=0.0), progress=False)
    assert "dof" not in pin.stats.stage_names
    bare = dataclasses.replace(sc, camera=dataclasses.replace(sc.camera, extra={}))
    np.testing.assert_array_equal(render(bare, progress=False).image, pin.image)


@pytest.mark.parametrize("method, keys", [("layered", {"dof_layers": 1}), ("layered", {"dof_layers": 4}),
                                          ("layered", {"dof_order": "thesis"}), ("gather", {})])
def test_focus_exactly_on_a_plane_is_the_pinhole_render_bit_for_bit(method, keys):
    # An oblique view of a plane perpendicular to the view axis at the focus distance:
    # the rounding of the ray parameters leaves circles of confusion of ~1e-14 pixels.
    pos, tgt = np.array([0.3, 0.2, 0.1]), np.array([1.3, -0.4, -5.0])
    fwd = (tgt - pos) / np.linalg.norm(tgt - pos)
    zf = 3.7
    u = np.cross(fwd, [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(fwd, u)
    origin = pos + zf * fwd
    plane = plane_object(origin=origin, edge_u=u, edge_v=v, infinite=True, texture=f"{TEX}/brick.png", filter="ewa")
    sc = _scene(plane, lens=f"aperture = 0.4\nfocus_distance = {zf}\ndof = \"{method}\"", fov=50.0,
                position=_vec(pos), look=_vec(tgt), size=(40, 36))
    sc = with_cam(sc, **keys)
    pin = render(with_cam(sc, aperture=0.0), progress=False).image
    r = render(sc, progress=False)
    assert "dof" in r.stats.stage_names
    coc = Lens.for_camera(sc.camera.camera(), 0.4, zf).coc(r.hits.dist)
    assert 0 < coc.max() < 1e-9  # not exactly zero: the exactness is the in-focus rule's
    np.testing.assert_array_equal(r.image, pin)


def test_focus_on_a_plane_the_reference_agrees_with_the_pinhole():
    sc = _scene(_square(4.0, 6.0, "1.0", f'texture = "{TEX}/brick.png"\nfilter = "ewa"'),
                lens="aperture = 0.5\nfocus_distance = 4.0\ndof = \"reference\"\ndof_samples = 16", size=(24, 24))
    pin = render(with_cam(sc, aperture=0.0), progress=False).image
    np.testing.assert_allclose(render(sc, progress=False).image, pin, atol=1e-9)


# --------------------------------------------------------------------------- energy, HDR, hard cases


@pytest.mark.parametrize("z, aperture, zf", [(2.0, 1.0, 6.0), (2.0, 4.0, 6.0), (12.0, 2.0, 4.0)])
@pytest.mark.parametrize("order", ["depth", "thesis"])
def test_a_blurred_hdr_point_keeps_its_energy(z, aperture, zf, order):
    # A 6 x 6 pixel-aligned square of radiance 1000 (camera fov 90, 64 px: its edges fall on
    # pixel boundaries), blurred over ~11-43 pixels in front of or behind the focus, on black.
    sc = _scene(_square(z, 0.1875 * z / 2), lens=f"aperture = {aperture}\nfocus_distance = {zf}\n"
                f"dof_order = \"{order}\"", size=(64, 64))
    pin = render(with_cam(sc, aperture=0.0), progress=False).image
    assert pin.sum() == 36 * 1000.0
    r = render(sc, progress=False).image
    assert r.sum() == pytest.approx(pin.sum(), rel=0.01)
    assert r.max() > 1.0  # HDR values pass unclamped
    assert r.max() < 0.8 * pin.max() and (r > 1.0).sum() > 3 * 36  # and are spread


def test_hdr_values_are_not_clamped_anywhere():
    sc = _scene(_square(2.0, 0.4, "[50.0, 2.0, 0.0]") + _square(6.0, 3.0, "[0.0, 0.5, 8.0]"),
                lens="aperture = 0.3\nfocus_distance = 6.0\ndof_layers = 2", size=(40, 40))
    for method in ("layered", "gather", "reference"):
        img = render(with_cam(sc, dof=method, dof_samples=16), progress=False).image
        assert np.isfinite(img).all()
        assert img[..., 0].max() > 20.0 and img[..., 2].max() > 7.0
        assert img.min() >= 0.0


def test_a_huge_aperture_blurs_beyond_the_frame_and_stays_finite():
    # Circles of confusion of hundreds of pixels on a 32 px frame: every output is a convex
    # combination of the fragments' colours (no overshoot, no NaN).
    sc = _scene(_square(1.0, 0.3, "[4.0, 0.0, 0.0]") + _square(3.0, 2.0, "[0.0, 1.0, 0.0]"),
                lens="aperture = 50.0\nfocus_distance = 2.0", size=(32, 32), background="[0.0, 0.0, 0.25]")
    cam = sc.camera.camera()
    assert Lens.for_camera(cam, 50.0, 2.0).coc(1.0) > 10 * 32
    for method in ("layered", "gather"):
        img = render(with_cam(sc, dof=method), progress=False).image
        assert np.isfinite(img).all()
        assert img.min() >= 0.0
        assert (img[..., 0] <= 4.0 + 1e-12).all() and (img[..., 1] <= 1.0 + 1e-12).all()
        assert (img[..., 2] <= 0.25 + 1e-12).all()
    lay = render(sc, progress=False).image
    assert np.ptp(lay[..., 0]) < 0.5  # blurred to nearly a constant


def test_objects_behind_the_camera_change_nothing():
    base = WALL + BAR
    behind = """
[[object]]
type = "box"
center = [0.0, 0.0, 1.5]
size = 1.0
color = [1.0, 0.0, 1.0]
[[object]]
type = "sphere"
center = [0.3, -0.2, 3.0]
radius = 0.8
color = [0.0, 1.0, 1.0]
"""
    lens = "aperture = 0.1\nfocus_distance = 6.0\ndof_samples = 8"
    a = _scene(base, lens=lens, fov=40.0, size=(32, 24))
    b = _scene(base + behind, lens=lens, fov=40.0, size=(32, 24))
    for method in ("layered", "gather", "reference"):
        ia = render(with_cam(a, dof=method), progress=False).image
        ib = render(with_cam(b, dof=method), progress=False).image
        np.testing.assert_array_equal(ia, ib, err_msg=method)


def test_an_infinite_plane_to_the_horizon():
    sc = load_scene(SCENES / "dof_far.toml", size=(48, 48))
    lens = Lens.for_camera(sc.camera.camera(), sc.camera.extra["aperture"], sc.camera.extra["focus_distance"])
    lay = render(sc, progress=False)
    ab = lay.data["dof"]["abuffer"]
    assert np.isfinite(lay.image).all()
    assert lay.stats.misses > 0  # the sky above the horizon
    ground = ab.obj == 0
    # The blur grows towards the horizon and stops at c(inf).
    assert np.abs(ab.coc[ground]).max() <= lens.coc_infinity + 1e-9
    far = ground & (ab.depth > 50 * sc.camera.extra["focus_distance"])
    assert far.any() and np.all(ab.coc[far] > 0.95 * lens.coc_infinity)
    ref = render(with_cam(sc, dof="reference", dof_samples=36), progress=False).image
    gat = render(with_cam(sc, dof="gather"), progress=False).image
    pin = render(with_cam(sc, aperture=0.0), progress=False).image
    assert rmse(lay.image, ref) < 0.6 * rmse(pin, ref)
    assert rmse(lay.image, ref) < rmse(gat, ref)


def test_one_layer_cannot_see_through_an_occluder_more_can():
    # A black bar 4.7 px wide, blurred over ~31 px in front of a lit wall: at its centre
    # the lens sees mostly wall. One layer has only the bar there.
    sc = _scene(WALL + BAR, lens="aperture = 0.25\nfocus_distance = 6.0\ndof_samples = 128", fov=40.0,
                size=(48, 24), background="0.0")
    cam = sc.camera.camera()
    x = int(cam.project(np.array([0.0, 0.0, -1.0]))[0])
    one = render(with_cam(sc, dof_layers=1), progress=False).image[:, x]
    two = render(with_cam(sc, dof_layers=2), progress=False).image[:, x]
    ref = render(with_cam(sc, dof="reference"), progress=False).image[:, x]
    gat = render(with_cam(sc, dof="gather"), progress=False).image[:, x]
    assert np.all(one == 0.0)  # the bar is black and nothing is behind it in one layer
    assert np.all(gat < 1e-12)  # the single-layer baseline neither
    assert ref.mean() > 0.1
    assert two.mean() > 0.6 * ref.mean()
    assert np.abs(two - ref).mean() < 0.5 * np.abs(one - ref).mean()


@pytest.mark.parametrize("method", ["layered", "gather", "reference"])
def test_the_same_frame_for_any_thread_count(monkeypatch, method):
    sc = with_cam(load_scene(SCENES / "dof_fence.toml", size=(40, 30)), dof=method, dof_samples=8)
    monkeypatch.setattr(threads, "MIN_PARALLEL_ROWS", 1)
    used = set()
    real_pool = threads._pool

    def pool(workers):
        used.add(workers)
        return real_pool(workers)

    monkeypatch.setattr(threads, "_pool", pool)
    frames = []
    for n in (1, 2, 3, 7):
        # for_row_blocks takes its worker count from numba's thread setting.
        monkeypatch.setattr(threads.numba, "get_num_threads", lambda n=n: n)
        frames.append(render(sc, progress=False).image)
    assert used == {2, 3, 7}  # the kernels really ran on that many threads
    for f in frames[1:]:
        np.testing.assert_array_equal(f, frames[0])


# --------------------------------------------------------------------------- accuracy


@pytest.fixture(scope="module")
def fence():
    """dof_fence at 64 x 64: the reference (96 rays per pixel), the see-through mask, gather, layered 1/2/4/8."""
    sc = load_scene(SCENES / "dof_fence.toml", size=(64, 64))
    ref = render(with_cam(sc, dof="reference", dof_samples=96), progress=False)
    out = {"ref": ref, "gather": render(with_cam(sc, dof="gather"), progress=False).image}
    for k in (1, 2, 4, 8):
        out[k] = render(with_cam(sc, dof_layers=k), progress=False)
    out["mask"] = see_through_mask(out[8].data["dof"]["abuffer"])
    out["thesis"] = render(with_cam(sc, dof_layers=4, dof_order="thesis"), progress=False).image
    return out


def test_layered_error_falls_with_layers_and_beats_gather_on_the_mask(fence):
    ref, mask = fence["ref"].image, fence["mask"]
    assert mask.sum() > 100
    err = {k: rmse(fence[k].image, ref, mask=mask) for k in (1, 2, 4, 8)}
    frame = {k: rmse(fence[k].image, ref) for k in (1, 2, 4, 8)}
    g = rmse(fence["gather"], ref, mask=mask)
    assert err[2] < 0.5 * err[1] and err[4] <= err[2] * 1.001 and err[8] <= err[4] * 1.001
    assert frame[4] < 0.5 * frame[1]
    assert err[4] < 0.5 * g  # at least 2x lower see-through error than the single-layer baseline
    assert err[1] > 0.8 * g  # one layer is no better than gather there: nothing to see through
    assert rmse(fence["thesis"], ref, mask=mask) < 0.5 * g


def test_the_mask_is_where_an_out_of_focus_bar_covers_the_wall(fence):
    ab = fence[8].data["dof"]["abuffer"]
    mask = fence["mask"]
    near = ab.layer(0, "coc")
    assert np.all(near[mask] <= -2.0)  # out-of-focus foreground in front of the focus
    assert np.all(ab.count()[mask] >= 2)  # something behind it
    # One layer records something behind a bar only at its edge pixels (sub-pixel rays).
    one = see_through_mask(fence[1].data["dof"]["abuffer"])
    assert not (one & ~mask).any() and one.sum() < mask.sum()


def test_the_reference_is_converged_within_its_reported_error():
    sc = load_scene(SCENES / "dof_fence.toml", size=(24, 24))
    lo = render(with_cam(sc, dof="reference", dof_samples=16, dof_seed=1), progress=False)
    hi = render(with_cam(sc, dof="reference", dof_samples=256, dof_seed=2), progress=False)
    e_lo = lo.data["dof"]["convergence"].rms_error
    e_hi = hi.data["dof"]["convergence"].rms_error
    assert 0 < e_hi < e_lo
    # Independent estimates: their difference has the two errors' combined size.
    d = rmse(lo.image, hi.image)
    assert 0.5 * np.hypot(e_lo, e_hi) < d < 1.6 * np.hypot(e_lo, e_hi)
    # Another seed at the same count agrees within its reported error.
    again = render(with_cam(sc, dof="reference", dof_samples=16, dof_seed=3), progress=False)
    assert rmse(again.image, lo.image) < 1.6 * np.sqrt(2) * e_lo


# --------------------------------------------------------------------------- effects combined


BUMP_WALL = plane_object(**{**WALL_KEYS, "uv_scale": 2.0, "filter": "fourier"},
                         normal_map=f"{(SAMPLES / 'normals').as_posix()}/grid_normal.png", bump="sbm",
                         more="[object.options.fourier]\nfrequencies = 16\n")


def test_dof_over_fourier_textures_and_sbm_bump_shading():
    lens = "aperture = 0.2\nfocus_distance = 6.0\ndof_layers = 3\ndof_samples = 64"
    top = "shading = \"phong\"\n[light]\ndirection = [0.3, 0.5, 1.0]\n"
    sc = _scene(BUMP_WALL + BAR, lens=lens, fov=40.0, size=(40, 24), extra_top=top)
    alone = _scene(BUMP_WALL, lens="aperture = 0.0", fov=40.0, size=(40, 24), extra_top=top)
    lay = render(sc, progress=False)
    assert {"texture", "bump", "lighting", "dof"} <= set(lay.stats.stage_names)
    ab = lay.data["dof"]["abuffer"]
    # The wall behind the bar (layer 1 at the centre ray) is shaded exactly as the
    # pinhole render shades the wall where nothing is in front of it.
    behind = (ab.source == 1) & (ab.obj == 0)
    assert behind.sum() > 20
    pin_alone = render(alone, progress=False).image.reshape(-1, 3)
    np.testing.assert_array_equal(ab.color[behind], pin_alone[ab.pixel[behind]])
    ref = render(with_cam(sc, dof="reference"), progress=False).image
    gat = render(with_cam(sc, dof="gather"), progress=False).image
    assert rmse(lay.image, ref) < 0.6 * rmse(gat, ref)


def test_reference_rejects_the_exact_ray_reference_filter():
    sc = _scene(_square(3.0, 2.0, "1.0", f'texture = "{TEX}/brick.png"\nfilter = "reference"\nuv_scale = 0.01\n'
                                         "[object.options.reference]\nexact = true"),
                lens="aperture = 0.1\nfocus_distance = 3.0\ndof = \"reference\"\ndof_samples = 2", size=(8, 8))
    with pytest.raises(SceneError) as info:
        render(sc, progress=False)
    assert info.value.key.endswith("options.reference.exact")
