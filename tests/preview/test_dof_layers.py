"""The A-buffer (edges, sub-pixel coverage, culling, the see-through mask) and the gather baseline."""

import dataclasses

import numpy as np
import pytest

from fourtex.preview.dof.gather import gather
from fourtex.preview.dof.layers import (
    BACKGROUND,
    CULL_PARALLAX,
    edge_pixels,
    see_through_mask,
    subpixel_offsets,
)
from fourtex.preview.pipeline import render
from fourtex.preview.scene import loads_scene


def _scene(objects, lens, size=(32, 32), fov=90.0):
    return loads_scene(f"""
background = 0.0
[camera]
position = [0.0, 0.0, 0.0]
look_at = [0.0, 0.0, -1.0]
fov = {fov}
size = [{size[0]}, {size[1]}]
{lens}
{objects}""")


def _quad(x0, x1, y0, y1, z, color="1.0"):
    return f"""
[[object]]
type = "plane"
origin = [{x0}, {y1}, {-z}]
edge_u = [{x1 - x0}, 0.0, 0.0]
edge_v = [0.0, {y0 - y1}, 0.0]
color = {color}
"""


WALL = _quad(-20.0, 20.0, -20.0, 20.0, 8.0, "0.5")


def _abuffer(scene):
    return render(scene, progress=False).data["dof"]["abuffer"]


def test_subpixel_offsets_are_a_grid_nearest_first():
    off = subpixel_offsets(4)
    assert off.shape == (16, 2)
    assert set(np.round(off[:, 0], 12)) == {-0.375, -0.125, 0.125, 0.375}
    r = np.hypot(off[:, 0], off[:, 1])
    assert np.all(np.diff(r) >= -1e-12)
    np.testing.assert_array_equal(subpixel_offsets(1), [[0.0, 0.0]])
    with pytest.raises(ValueError):
        subpixel_offsets(0)


def test_edge_pixels_flag_both_sides_of_a_boundary():
    obj = np.zeros((2, 5 * 4), np.int32)
    obj[0].reshape(4, 5)[:, 3:] = 1  # a vertical edge between columns 2 and 3
    face = np.zeros_like(obj, dtype=np.int8)
    e = edge_pixels(obj, face, 5, 4).reshape(4, 5)
    assert e[:, 2:4].all() and not e[:, :2].any() and not e[:, 4].any()
    face[1, 7] = 3  # a different face of a deeper layer is an edge too
    e = edge_pixels(obj, face, 5, 4).reshape(4, 5)
    assert e[0:3, 1:4].all()


def test_a_bar_thinner_than_a_pixel_keeps_its_true_coverage():
    # At 32 px over 90 degrees a pixel is 1/16 of the depth. A bar 0.6 pixels wide over the
    # centre of column 19: the pinhole shows it as a whole pixel per row, the blurred
    # A-buffer with the share of the 4 x 4 sub-pixel rays it covers (2 columns of 4).
    z = 2.0
    px = 2 * z / 32
    bar = _quad(3 * px + 0.2 * px, 3 * px + 0.8 * px, -4.0, 4.0, z)
    sc = _scene(bar + WALL, "aperture = 0.5\nfocus_distance = 8.0")
    ab = _abuffer(sc)
    frag = ab.obj == 0
    assert set(ab.pixel[frag] % 32) == {19}
    np.testing.assert_allclose(ab.coverage[frag], 0.5)
    pin = render(dataclasses.replace(sc, camera=dataclasses.replace(sc.camera, extra={})), progress=False)
    assert (pin.obj == 0).sum() == 32  # one whole pixel per row
    # The white bar over the 0.5 grey wall adds (1 - 0.5) x its width of light per row: the
    # pinhole a whole pixel's worth, the blurred A-buffer its true half pixel (blurring
    # conserves it).
    lay = render(sc, progress=False).image
    assert (pin.image[8:24] - 0.5).sum() / 16 == pytest.approx(0.5)
    assert (lay[8:24] - 0.5).sum() / 16 == pytest.approx(0.25, rel=0.02)


def test_coverage_is_the_centre_ray_in_focus_and_the_area_out_of_focus():
    # A square whose edge cuts pixels through their centres' left: in focus the edge pixel
    # is the centre ray's verdict (0 or 1), out of focus its area share.
    z = 4.0
    px = 2 * z / 32
    sq = _quad(-0.7 * px, 5 * px, -5 * px, 5 * px, z)
    for zf, want in ((4.0, 1.0), (40.0, 0.75)):
        ab = _abuffer(_scene(sq + WALL, f"aperture = 0.3\nfocus_distance = {zf}"))
        edge = (ab.obj == 0) & (ab.pixel % 32 == 15) & (ab.pixel // 32 == 14)
        assert edge.sum() == 1
        assert ab.coverage[edge][0] == pytest.approx(want, abs=1e-12)


def test_culling_behind_opaque_in_focus_and_behind_the_focus():
    near = _quad(-1.0, 1.0, -1.0, 1.0, 3.0, "0.2")
    mid = _quad(-2.0, 2.0, -2.0, 2.0, 5.0, "0.4")
    centre = 16 * 32 + 16
    # In focus at 3: nothing behind the near square survives at its interior pixels.
    ab = _abuffer(_scene(near + mid + WALL, "aperture = 1.0\nfocus_distance = 3.0\ndof_layers = 4"))
    sl = slice(ab.offsets[centre], ab.offsets[centre + 1])
    assert list(ab.obj[sl]) == [0]
    assert ab.stats["culled_behind_opaque"] > 0
    # Focused nearer than everything: the near square is behind the focus and opaque.
    ab = _abuffer(_scene(near + mid + WALL, "aperture = 1.0\nfocus_distance = 1.0\ndof_layers = 4"))
    sl = slice(ab.offsets[centre], ab.offsets[centre + 1])
    assert list(ab.obj[sl]) == [0]
    # Focused far away: the near square is in front and out of focus, both layers behind stay.
    ab = _abuffer(_scene(near + mid + WALL, "aperture = 1.0\nfocus_distance = 8.0\ndof_layers = 4"))
    sl = slice(ab.offsets[centre], ab.offsets[centre + 1])
    assert list(ab.obj[sl]) == [0, 1, 2]
    # Without an escape behind the last layer the background never appears at the centre.
    assert BACKGROUND not in ab.obj[sl]


def test_culling_drops_a_surface_at_nearly_the_same_depth_behind_an_opaque_one():
    # Two squares 1 mm apart far in front of the focus: their lens parallax is far below
    # a pixel, so the one behind is hidden from every lens point.
    a = _quad(-1.0, 1.0, -1.0, 1.0, 2.0, "0.2")
    b = _quad(-1.0, 1.0, -1.0, 1.0, 2.001, "0.9")
    sc = _scene(a + b + WALL, "aperture = 0.3\nfocus_distance = 8.0\ndof_layers = 3")
    ab = _abuffer(sc)
    centre = 16 * 32 + 16
    sl = slice(ab.offsets[centre], ab.offsets[centre + 1])
    assert list(ab.obj[sl]) == [0, 2]  # b dropped, the wall kept
    assert ab.stats["culled_same_depth"] > 0
    lens_par = abs(ab.coc[sl][0] - (0.3 * (1 / 8 - 1 / 2.001) * 16))
    assert lens_par < CULL_PARALLAX


def test_see_through_mask_needs_an_out_of_focus_foreground_with_something_behind():
    bar = _quad(-0.05, 0.05, -3.0, 3.0, 1.0, "0.1")
    sc = _scene(bar + WALL, "aperture = 0.4\nfocus_distance = 8.0\ndof_layers = 2", fov=60.0)
    mask = see_through_mask(_abuffer(sc))
    cols = np.flatnonzero(mask.any(axis=0))
    assert mask.sum() > 0 and cols.min() >= 14 and cols.max() <= 18  # inside the bar's columns
    # In focus there is no see-through.
    infocus = _scene(bar + WALL, "aperture = 0.4\nfocus_distance = 1.0\ndof_layers = 2", fov=60.0)
    assert not see_through_mask(_abuffer(infocus)).any()


# --------------------------------------------------------------------------- gather


def test_gather_in_focus_is_the_input_bit_for_bit(rng):
    W, H = 40, 30
    img = rng.uniform(0, 3, (W * H, 3))
    z = rng.uniform(1, 10, W * H)
    np.testing.assert_array_equal(gather(img, z, np.zeros(W * H), W, H), img)
    # Sharp pixels next to blurred ones keep their value when nothing nearer reaches them.
    coc = np.zeros(W * H)
    coc[: W * 5] = 8.0  # top rows blurred, behind the others
    z2 = np.where(coc > 0, 20.0, 2.0)
    out = gather(img, z2, coc, W, H)
    np.testing.assert_array_equal(out[W * 12:], img[W * 12:])


def test_gather_has_no_see_through_and_a_halo(rng):
    # An out-of-focus square in front of a sharp wall: inside it the baseline shows only
    # the square (no see-through), outside it bleeds over the wall (the halo).
    W = H = 48
    y, x = np.divmod(np.arange(W * H), W)
    sq = (abs(x - 24) <= 5) & (abs(y - 24) <= 5)
    img = np.where(sq[:, None], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    z = np.where(sq, 1.0, 6.0)
    coc = np.where(sq, -12.0, 0.0)
    out = gather(img, z, coc, W, H).reshape(H, W, 3)
    np.testing.assert_allclose(out[24, 24], [1.0, 0.0, 0.0])  # no wall behind the square
    assert out[24, 31, 0] > 0.1  # halo two pixels outside
    assert out[24, 45, 0] < 1e-12  # beyond the reach of the blur
    np.testing.assert_allclose(out.sum(axis=2), 1.0, atol=1e-12)  # convex combinations
    with pytest.raises(ValueError):
        gather(img[:10], z, coc, W, H)
