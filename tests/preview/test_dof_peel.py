"""Depth peeling: trace_layers (layer 0 is trace bit for bit) and the compiled caster against the numpy
intersections."""

import numpy as np
import pytest

from fourtex.preview.geometry import Box, Camera, Plane, Sphere, cast, hits_at, pack_primitives, trace, trace_layers
from fourtex.preview.scene import load_scene
from helpers import SAMPLES

FIELDS = ("obj", "face", "dist", "st", "dst", "position", "normal", "valid")


def _numpy_peel(prims, o, d, layers):
    """Independent peel: every primitive's own intersect, sorted (misses last, ties by index)."""
    n = d.shape[0]
    hit = np.zeros((n, len(prims)), bool)
    dist = np.full((n, len(prims)), np.inf)
    face = np.zeros((n, len(prims)), np.int8)
    for k, p in enumerate(prims):
        hit[:, k], dist[:, k], face[:, k] = p.intersect(o, d)
    key = np.where(hit, dist, np.nan)
    order = np.argsort(key, axis=1, kind="stable")[:, :layers]
    rows = np.arange(n)[:, None]
    h = hit[rows, order]
    return np.where(h, order, -1), np.where(h, face[rows, order], 0), np.where(h, dist[rows, order], np.inf)


SCENE_PRIMS = [
    Plane((0, 0, 0), (1, 0, 0), (0, 0, 1), infinite=True),
    Plane((-1, -1, -3), (2, 0, 0), (0, 2, 0)),
    Box((0.3, 0.5, -2.0), (0.6, 0.8, 0.5), rotate=(10, 30, 5)),
    Box((-0.6, 0.4, -4.0), 1.0),
    Sphere((0.2, 0.6, -3.0), 0.5),
    Sphere((-0.3, 0.3, -1.5), 0.2, rotate=(0, 40, 0)),
]


@pytest.mark.parametrize("name", ["sphere", "cube", "slope", "dof_fence", "dof_spheres"])
def test_layer_zero_is_trace_bit_for_bit(name):
    sc = load_scene(SAMPLES / "scenes" / f"{name}.toml", size=(72, 40))
    cam = sc.camera.camera(shift=(0.3, -0.1))
    X, Y = cam.pixel_centers()
    ref = trace(cam, sc.primitives, X, Y)
    layers = trace_layers(cam, sc.primitives, X, Y, layers=3)
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(layers[0], f), getattr(ref, f), err_msg=f)


def test_deeper_layers_are_the_numpy_peel():
    cam = Camera.look_at((0.1, 1.0, 1.5), (0.0, 0.3, -3.0), fov=70.0, size=(80, 60))
    X, Y = cam.pixel_centers()
    K = 5
    layers = trace_layers(cam, SCENE_PRIMS, X, Y, layers=K)
    obj, face, dist = _numpy_peel(SCENE_PRIMS, cam.position, cam.directions(X, Y), K)
    assert (obj[:, 2] >= 0).sum() > 100  # three surfaces deep somewhere
    for k in range(K):
        np.testing.assert_array_equal(layers[k].obj, obj[:, k])
        np.testing.assert_array_equal(layers[k].face, face[:, k])
        fin = np.isfinite(dist[:, k])
        np.testing.assert_array_equal(np.isfinite(layers[k].dist), fin)
        np.testing.assert_allclose(layers[k].dist[fin], dist[fin, k], rtol=1e-12)
        # Exact differentials of the deeper layers: what surface_differentials gives the numpy hit.
        if k:
            ex = hits_at(SCENE_PRIMS, cam.position, cam.directions(X, Y), obj[:, k], face[:, k], dist[:, k],
                         cam.d_dX, cam.d_dY)
            np.testing.assert_array_equal(layers[k].valid, ex.valid)
            np.testing.assert_allclose(layers[k].st[ex.valid], ex.st[ex.valid], rtol=1e-9, atol=1e-12)
    lite = trace_layers(cam, SCENE_PRIMS, X, Y, layers=K, first=layers[0], differentials=False)
    assert lite[0] is layers[0]
    for k in range(1, K):
        np.testing.assert_array_equal(lite[k].obj, layers[k].obj)
        np.testing.assert_array_equal(lite[k].dist, layers[k].dist)
        assert not lite[k].valid.any() and np.isnan(lite[k].st).all()


def test_cast_agrees_with_intersect_on_hard_rays(rng):
    # Random origins (some inside the boxes and spheres), random directions, and rays
    # exactly parallel to the infinite plane (a horizon hit at +inf).
    n = 20000
    o = rng.uniform(-1.5, 1.5, (n, 3)) + np.array([0.0, 0.5, -2.5])
    d = rng.normal(size=(n, 3))
    d[:500, 1] = 0.0  # parallel to the y = 0 plane
    packed = pack_primitives(SCENE_PRIMS)
    obj, face, dist = cast(packed, o, d, layers=len(SCENE_PRIMS))
    for i in range(0, n, 4000):
        sl = slice(i, i + 4000)
        for row in range(sl.start, sl.stop, 97):
            for k, p in enumerate(SCENE_PRIMS):
                h, t, f = p.intersect(o[row], d[row:row + 1])
                slots = np.flatnonzero(obj[row] == k)
                assert bool(h[0]) == (slots.size == 1), (row, k)
                if h[0]:
                    j = slots[0]
                    assert face[row, j] == f[0]
                    assert dist[row, j] == pytest.approx(t[0], rel=1e-12) or dist[row, j] == t[0]
    horizon = (obj[:500] == 0).any(axis=1)
    assert horizon.sum() > 100 and np.all(np.isinf(dist[:500][obj[:500] == 0]))
    # Sorted, misses last, and the same for any thread count.
    fin = np.where(obj >= 0, dist, np.inf)
    assert np.all(fin[:, 1:] >= fin[:, :-1])
    o1 = cast(packed, o, d, layers=3, workers=1)
    o3 = cast(packed, o, d, layers=3, workers=3)
    for a, b in zip(o1, o3, strict=True):
        np.testing.assert_array_equal(a, b)


def test_pack_rejects_unknown_primitives():
    with pytest.raises(ValueError, match="cannot pack"):
        pack_primitives([object()])
    with pytest.raises(ValueError, match="layers"):
        trace_layers(Camera.look_at((0, 0, 0), (0, 0, -1)), SCENE_PRIMS, [0.5], [0.5], layers=0)
