"""Ray casting, texture coordinates and analytic ray-differential Jacobians."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fourtex.preview.geometry import Box, Camera, Plane, Sphere, exact_st, rotation_matrix, trace


def _cam(pos, look, up=(0, 1, 0), fov=50.0, size=(48, 40), shift=(0, 0)):
    return Camera.look_at(pos, look, up, fov, size, shift)


def _fd_jacobian(cam, prims, X, Y, h):
    """Central differences of (s, t) over screen offsets, plus a mask of samples whose
    four neighbours hit the same object and face (no edge or silhouette crossed)."""
    c = trace(cam, prims, X, Y)
    xp, xm = trace(cam, prims, X + h, Y), trace(cam, prims, X - h, Y)
    yp, ym = trace(cam, prims, X, Y + h), trace(cam, prims, X, Y - h)
    fd = np.stack([(xp.st - xm.st) / (2 * h), (yp.st - ym.st) / (2 * h)], axis=-1)
    same = c.valid.copy()
    for o in (xp, xm, yp, ym):
        same &= (o.obj == c.obj) & (o.face == c.face) & o.valid
    return c, fd, same


SCENES = {
    "plane": (
        _cam((0.3, 1.2, 4.0), (0, 0, 0)),
        [Plane((-3, 0, -3), (6, 0, 0), (0, 0, 6), uv_scale=(3, 2), uv_offset=(0.1, -5))],
    ),
    "plane_grazing": (
        _cam((0, 0.2, 0), (0, 0.1, -5), fov=70),
        [Plane((0, 0, 0), (1, 0, 0.2), (0, 0, 1), infinite=True)],
    ),
    "box": (
        _cam((2.5, 1.8, 3.3), (0, 0, 0), fov=40),
        [Box((0, 0, 0), (2.0, 1.5, 1.0), rotate=(20, 30, 5), uv_scale=2)],
    ),
    "sphere": (
        _cam((0.4, 0.9, 3.5), (0, 0, 0), fov=45),
        [Sphere((0, 0, 0), 1.1, rotate=(15, 40, -10), uv_scale=(2, 1))],
    ),
    "mixed": (
        _cam((0.3, 1.2, 4), (0, 0, 0)),
        [Plane((-3, 0, -3), (6, 0, 0), (0, 0, 6)), Box((0, 0.5, 0), 1.0, rotate=(20, 30, 5)),
         Sphere((1.5, 0.6, 0.5), 0.6)],
    ),
}


@pytest.mark.parametrize("name", sorted(SCENES))
def test_jacobian_matches_central_differences(name):
    cam, prims = SCENES[name]
    X, Y = cam.pixel_centers()
    h = 1e-4
    c, fd, same = _fd_jacobian(cam, prims, X, Y, h)
    # The sphere's longitude wraps (s jumps by uv_scale at the seam): skip pixels
    # whose differences straddle it; a wrong Jacobian could not produce such a jump.
    same &= np.abs(fd).max(axis=(1, 2)) * 2 * h < 0.25
    assert same.sum() > 0.2 * X.size
    scale = np.abs(c.dst[same]).max(axis=(1, 2))
    err = np.abs(fd[same] - c.dst[same]).max(axis=(1, 2)) / scale
    # Central differences have O(h^2) truncation and O(eps/h) rounding error.
    assert np.median(err) < 1e-7
    assert err.max() < 2e-5


def _plane_homography(cam, plane):
    """Screen <- (a, b) homography of a plane from forward projection (independent of
    the ray casting): homogeneous (X w, Y w, w) = M @ (a, b, 1)."""
    p = cam.pixel_scale
    W, H = cam.width, cam.height
    cols = [plane.edge_u, plane.edge_v, plane.origin - cam.position]
    w_row = np.array([cam.forward @ c for c in cols]) * p
    x_row = np.array([cam.right @ c for c in cols]) + 0.5 * W * w_row
    y_row = -np.array([cam.up @ c for c in cols]) + 0.5 * H * w_row
    return np.stack([x_row, y_row, w_row])


@pytest.mark.parametrize("look", [(0, 0, 0), (1.0, -0.5, 0.3)])
def test_plane_jacobian_equals_projective_derivative(look):
    cam = _cam((0.5, 2.0, 3.0), look, fov=60, size=(31, 23))
    plane = Plane((-2, 0, -2), (4, 0.5, 0), (0.3, 0, 4), infinite=True, uv_scale=(2, 3))
    Hinv = np.linalg.inv(_plane_homography(cam, plane))
    X, Y = cam.pixel_centers()
    c = trace(cam, [plane], X, Y)
    m = c.valid
    assert m.sum() > 100
    q = np.stack([X, Y, np.ones_like(X)])[:, m]
    n = Hinv @ q
    ab = n[:2] / n[2]
    # Quotient rule: d(n_i / n_3)/dX_j = (Hinv[i, j] n_3 - n_i Hinv[2, j]) / n_3^2.
    n3 = n[2][:, None, None]
    dab = (Hinv[None, :2, :2] * n3 - n[:2].T[:, :, None] * Hinv[2, :2][None, None, :]) / n3**2
    np.testing.assert_allclose(c.st[m], (ab * plane.uv_scale[:, None]).T, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(c.dst[m], dab * plane.uv_scale[None, :, None], rtol=1e-9, atol=1e-12)


def test_fronto_parallel_plane_is_exactly_affine():
    # A plane parallel to the image plane maps screen to texture affinely: J predicts
    # any offset exactly, not just to first order.
    cam = _cam((0, 0, 5), (0, 0, 0), fov=40, size=(17, 13))
    plane = Plane((-4, 4, 0), (8, 0, 0), (0, -8, 0), uv_scale=(1.5, 2.5), uv_offset=(3, -1))
    X, Y = cam.pixel_centers()
    c = trace(cam, [plane], X, Y)
    assert c.valid.all()
    J = c.dst[0]
    np.testing.assert_allclose(c.dst, np.broadcast_to(J, c.dst.shape), rtol=1e-12)
    pred = c.st[0][:, None] + (J @ np.stack([X - X[0], Y - Y[0]]))
    np.testing.assert_allclose(c.st, pred.T, rtol=1e-12, atol=1e-12)
    # Texture s grows to the right and t downwards; no shear.
    assert J[0, 0] > 0 and J[1, 1] > 0 and abs(J[0, 1]) < 1e-15 and abs(J[1, 0]) < 1e-15


# ---------------------------------------------------------------- uv of known rays


def _square_cam(pos, look, up=(0, 1, 0)):
    # fov 90 on 2x2 pixels: direction = forward + (X - 1) right - (Y - 1) up exactly.
    return _cam(pos, look, up, fov=90.0, size=(2, 2))


def _screen_of(cam, P):
    X, Y, z = cam.project(np.asarray(P, float))
    assert z > 0
    return np.array([X]), np.array([Y])


def test_plane_uv_of_known_rays():
    cam = _square_cam((0, 0, 0), (0, 0, -1))
    plane = Plane((-1, 1, -2), (2, 0, 0), (0, -2, 0), uv_scale=(2, 3), uv_offset=(0.25, -1))
    c = trace(cam, [plane], np.array([1.0]), np.array([1.0]))
    np.testing.assert_allclose(c.st[0], [0.25 + 2 * 0.5, -1 + 3 * 0.5], rtol=1e-15)
    np.testing.assert_allclose(c.position[0], [0, 0, -2], atol=1e-15)
    # Ray towards (0.3, -0.4, -2): direction (0.15, -0.2, -1) -> X = 1.15, Y = 1.2.
    c = trace(cam, [plane], np.array([1.15]), np.array([1.2]))
    np.testing.assert_allclose(c.position[0], [0.3, -0.4, -2], rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(c.st[0], [0.25 + 2 * 0.65, -1 + 3 * 0.7], rtol=1e-14)
    # Outside the parallelogram: a miss; infinite: a hit with a > 1.
    c = trace(cam, [plane], np.array([1.9]), np.array([1.0]))
    assert c.obj[0] == -1 and not c.valid[0] and np.isnan(c.st[0]).all()
    inf = Plane((-1, 1, -2), (2, 0, 0), (0, -2, 0), infinite=True)
    c = trace(cam, [inf], np.array([1.9]), np.array([1.0]))
    np.testing.assert_allclose(c.st[0], [(1.8 + 1) / 2, 0.5], rtol=1e-14)


# For each box face, a camera outside it (looking at the face centre, with the up
# vector under which the face is upright) and the expected (a, b) of a point on it.
FACE_VIEWS = [
    # face, camera position, up, point on the face (unit half-size box), expected (a, b)
    (0, (5, 0, 0), (0, 1, 0), (1, 0.5, -0.25), (0.625, 0.25)),
    (1, (-5, 0, 0), (0, 1, 0), (-1, 0.5, -0.25), (0.375, 0.25)),
    (2, (0, 5, 0), (0, 0, -1), (0.5, 1, -0.25), (0.75, 0.375)),
    (3, (0, -5, 0), (0, 0, 1), (0.5, -1, -0.25), (0.75, 0.625)),
    (4, (0, 0, 5), (0, 1, 0), (0.5, 0.25, 1), (0.75, 0.375)),
    (5, (0, 0, -5), (0, 1, 0), (0.5, 0.25, -1), (0.25, 0.375)),
]


@pytest.mark.parametrize("face,pos,up,point,ab", FACE_VIEWS)
def test_box_faces_uv_and_upright(face, pos, up, point, ab):
    box = Box((0, 0, 0), 2.0, uv_scale=(1, 1))
    cam = _cam(pos, (0, 0, 0), up, fov=40, size=(9, 9))
    c = trace(cam, [box], np.array([4.5]), np.array([4.5]))
    assert c.face[0] == face
    np.testing.assert_allclose(c.st[0], [0.5, 0.5], atol=1e-14)
    J = c.dst[0]
    # Seen from outside with this up vector the texture is upright: s right, t down.
    assert J[0, 0] > 0 and J[1, 1] > 0
    assert abs(J[0, 1]) < 1e-12 * J[0, 0] and abs(J[1, 0]) < 1e-12 * J[1, 1]
    X, Y = _screen_of(cam, point)
    c = trace(cam, [box], X, Y)
    assert c.face[0] == face
    np.testing.assert_allclose(c.st[0], ab, rtol=1e-12, atol=1e-13)


def test_box_rotation_and_inside_view():
    # Rotated 90 degrees about y, the local +Z face looks along world +x.
    box = Box((1, 2, 3), (2, 2, 2), rotate=(0, 90, 0))
    cam = _cam((6, 2, 3), (1, 2, 3), fov=40, size=(9, 9))
    c = trace(cam, [box], np.array([4.5]), np.array([4.5]))
    assert c.face[0] == 4
    np.testing.assert_allclose(c.position[0], [2, 2, 3], atol=1e-12)
    np.testing.assert_allclose(c.normal[0], [1, 0, 0], atol=1e-12)
    # From inside, the ray leaves through a far face at a positive distance.
    cam = _cam((1, 2, 3), (1, 2, -10), fov=40, size=(9, 9))
    c = trace(cam, [box], np.array([4.5]), np.array([4.5]))
    assert c.obj[0] == 0 and c.valid[0]
    np.testing.assert_allclose(c.position[0], [1, 2, 2], atol=1e-12)


def test_sphere_uv_of_known_rays():
    sph = Sphere((0, 0, 0), 1.0)
    cam = _cam((0, 0, 5), (0, 0, 0), fov=40, size=(9, 9))
    c = trace(cam, [sph], np.array([4.5]), np.array([4.5]))
    np.testing.assert_allclose(c.position[0], [0, 0, 1], atol=1e-14)
    np.testing.assert_allclose(c.st[0], [0.5, 0.5], atol=1e-15)
    theta, phi = math.radians(60), math.radians(40)
    P = (math.sin(theta) * math.sin(phi), math.cos(theta), math.sin(theta) * math.cos(phi))
    c = trace(cam, [sph], *_screen_of(cam, P))
    np.testing.assert_allclose(c.position[0], P, atol=1e-13)
    np.testing.assert_allclose(c.st[0], [40 / 360 + 0.5, 60 / 180], rtol=1e-12)
    # Scaled, moved and rotated: the same surface point in the local frame.
    R = rotation_matrix((0, 30, 0))
    sph2 = Sphere((1, -1, 2), 2.0, rotate=(0, 30, 0), uv_scale=(2, 3), uv_offset=(1, 1))
    Pw = np.array([1, -1, 2]) + 2.0 * (R @ np.array(P))
    cam2 = _cam(Pw + 3 * (R @ np.array(P)), Pw, fov=30, size=(9, 9))
    c = trace(cam2, [sph2], np.array([4.5]), np.array([4.5]))
    np.testing.assert_allclose(c.position[0], Pw, atol=1e-12)
    np.testing.assert_allclose(c.st[0], [1 + 2 * (40 / 360 + 0.5), 1 + 3 * (60 / 180)], rtol=1e-12)


# ---------------------------------------------------------------- degenerate rays


@pytest.mark.parametrize("size", [(7, 5), (1, 1), (3, 9)])
def test_horizon_rays_are_invalid_not_nan(size):
    W, H = size
    # Looking exactly horizontally with an odd height: the centre row is parallel to
    # the infinite ground plane and meets it at the horizon.
    cam = _cam((0, 1, 0), (0, 1, -1), fov=60, size=size)
    plane = Plane((0, 0, 0), (1, 0, 0), (0, 0, 1), infinite=True)
    X, Y = cam.pixel_centers()
    c = trace(cam, [plane], X, Y)
    row = (Y - 0.5).astype(int)
    mid = H // 2
    assert (c.invalid == (row == mid)).all()
    assert c.invalid.sum() == W
    assert (c.obj[row < mid] == -1).all()           # sky
    assert c.valid[row > mid].all()                 # ground
    assert np.isinf(c.dist[row == mid]).all()
    assert not np.isnan(c.dist).any()


def test_near_parallel_rays_overflow_to_invalid():
    # The ray's slope is 1e-300: the hit is at ~1e300 and the Jacobian overflows.
    cam = _cam((0, 1, 0), (0, 1, -1), fov=60, size=(4, 4), shift=(0, 1e-300))
    plane = Plane((0, 0, 0), (1, 0, 0), (0, 0, 1), infinite=True)
    c = trace(cam, [plane], np.array([2.0]), np.array([2.0]))
    assert c.obj[0] == 0 and not c.valid[0] and c.invalid[0]
    assert not np.isfinite(c.dst[0]).all()
    # Slope 1e-100: far but representable, a valid (huge) footprint.
    cam = _cam((0, 1, 0), (0, 1, -1), fov=60, size=(4, 4), shift=(0, 1e-100))
    c = trace(cam, [plane], np.array([2.0]), np.array([2.0]))
    assert c.valid[0] and np.abs(c.dst[0]).max() > 1e150


def test_geometry_behind_camera_is_missed():
    cam = _cam((0, 0, 0), (0, 0, -1), fov=60, size=(5, 5))
    prims = [Plane((-1, 1, 2), (2, 0, 0), (0, -2, 0), infinite=True), Box((0, 0, 5), 1.0),
             Sphere((0, 0, 3), 1.0)]
    c = trace(cam, prims, *cam.pixel_centers())
    assert (c.obj == -1).all() and not c.invalid.any()


def test_sphere_pole_is_invalid():
    cam = _cam((0, 5, 0), (0, 0, 0), up=(0, 0, -1), fov=20, size=(5, 5))
    c = trace(cam, [Sphere((0, 0, 0), 1.0)], *cam.pixel_centers())
    assert c.invalid.sum() == 1 and c.invalid[12]
    assert c.valid.sum() == c.obj.size - 1 - (c.obj == -1).sum()


def test_nearest_object_wins_and_t_min_peels():
    cam = _cam((0, 0, 5), (0, 0, 0), fov=20, size=(3, 3))
    front = Plane((-5, 5, 1), (10, 0, 0), (0, -10, 0))
    back = Plane((-5, 5, -1), (10, 0, 0), (0, -10, 0))
    X, Y = cam.pixel_centers()
    for order in ([front, back], [back, front]):
        c = trace(cam, order, X, Y)
        assert (np.asarray(order)[c.obj] == front).all()
    c = trace(cam, [front, back], X, Y)
    peeled = trace(cam, [front, back], X, Y, t_min=c.dist)
    assert (peeled.obj == 1).all()


def test_camera_project_inverts_directions_and_rejects_degenerates():
    cam = _cam((1, 2, 3), (0, 0, 0), fov=35, size=(11, 7), shift=(0.25, -0.5))
    X = np.array([0.0, 3.3, 10.9])
    Y = np.array([6.5, 0.1, 3.0])
    d = cam.directions(X, Y)
    Xp, Yp, z = cam.project(cam.position + 2.5 * d)
    np.testing.assert_allclose(Xp, X, rtol=1e-13)
    np.testing.assert_allclose(Yp, Y, rtol=1e-13)
    np.testing.assert_allclose(cam.d_dX, (cam.directions(1.0, 0.0) - cam.directions(0.0, 0.0)), rtol=1e-13)
    for bad in [dict(look_at=(1, 2, 3)), dict(up=(1, 2, 3)), dict(fov=0.0), dict(fov=180.0),
                dict(size=(0, 4))]:
        kw = dict(position=(1, 2, 3), look_at=(0, 0, 0), up=(0, 1, 0), fov=40, size=(4, 4)) | bad
        with pytest.raises(ValueError):
            Camera.look_at(**kw)


@pytest.mark.parametrize("bad", [
    lambda: Plane((0, 0, 0), (1, 0, 0), (2, 0, 0)),
    lambda: Plane((0, 0, 0), (0, 0, 0), (0, 1, 0)),
    lambda: Box((0, 0, 0), (1, 0, 1)),
    lambda: Sphere((0, 0, 0), 0.0),
    lambda: Sphere((0, 0, 0), 1.0, uv_scale=(np.nan, 1)),
])
def test_degenerate_primitives_raise(bad):
    with pytest.raises(ValueError):
        bad()


# ---------------------------------------------------------------- exact rays


@pytest.mark.parametrize("name", ["plane", "box", "sphere"])
def test_exact_st_matches_trace_and_first_order(name):
    cam, prims = SCENES[name]
    prim = prims[0]
    X, Y = cam.pixel_centers()
    c = trace(cam, prims, X, Y)
    m = np.flatnonzero(c.valid)[::7]
    xy = np.stack([X[m], Y[m]], axis=-1)
    rng = np.random.default_rng(1)
    off = rng.uniform(-1, 1, size=(m.size, 5, 2)) * 1e-3
    off[:, 0] = 0
    s, t = exact_st(cam, prim, xy, off)
    np.testing.assert_allclose(s[:, 0], c.st[m, 0], rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(t[:, 0], c.st[m, 1], rtol=1e-13, atol=1e-13)
    pred = c.st[m][:, None, :] + np.einsum("nij,nmj->nmi", c.dst[m], off)
    got = np.stack([s, t], axis=-1)
    # Second-order remainder: |offset|^2 times the Jacobian's variation (tiny here).
    scale = np.abs(c.dst[m]).max(axis=(1, 2))[:, None, None]
    seam = np.abs(got - c.st[m][:, None, :]) > 0.25
    err = np.where(seam, 0.0, np.abs(got - pred)) / scale
    assert err.max() < 1e-4


def test_exact_st_on_box_stays_on_the_centre_face():
    # Offsets reaching past the edge continue on the plane of the face hit at the centre.
    box = Box((0, 0, 0), 2.0)
    cam = _cam((0, 0, 5), (0, 0, 0), fov=40, size=(9, 9))
    xy = np.array([[4.5, 4.5]])
    X_edge = cam.project(np.array([1.0, 0.0, 1.0]))[0]
    off = np.array([[[0.0, 0.0], [X_edge - 4.5 + 2.0, 0.0]]])
    s, t = exact_st(cam, box, xy, off)
    assert s[0, 0] == pytest.approx(0.5) and s[0, 1] > 1.0  # beyond a = 1, same face
    np.testing.assert_allclose(t[0], 0.5, atol=1e-13)


# ---------------------------------------------------------------- property tests

angles = st.floats(-180, 180, allow_nan=False)


@settings(max_examples=25, deadline=None)
@given(rx=angles, ry=angles, rz=angles, kind=st.sampled_from(["box", "sphere"]),
       az=st.floats(0, 2 * math.pi), el=st.floats(-1.2, 1.2), dist=st.floats(2.5, 40))
def test_jacobian_property_random_poses(rx, ry, rz, kind, az, el, dist):
    prim = (Box((0.2, -0.1, 0.3), (1.0, 1.7, 0.6), rotate=(rx, ry, rz), uv_scale=(3, 1)) if kind == "box"
            else Sphere((0.2, -0.1, 0.3), 0.8, rotate=(rx, ry, rz), uv_scale=(1, 2)))
    pos = dist * np.array([math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az)])
    cam = _cam(pos + np.array([0.2, -0.1, 0.3]), (0.2, -0.1, 0.3), fov=max(6.0, 60 / dist * 3), size=(12, 12))
    X, Y = cam.pixel_centers()
    h = 1e-4
    c, fd, same = _fd_jacobian(cam, [prim], X, Y, h)
    same &= np.abs(fd).max(axis=(1, 2)) * 2 * h < 0.25
    if not same.any():
        return
    scale = np.abs(c.dst[same]).max(axis=(1, 2))
    err = np.abs(fd[same] - c.dst[same]).max(axis=(1, 2)) / scale
    assert np.median(err) < 1e-6
