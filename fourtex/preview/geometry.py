"""Analytic ray casting: camera rays, ray-primitive hits, texture coordinates and exact Jacobians.

Screen conventions (docs/design.md §1): continuous screen coordinates ``(X, Y)`` in pixels, X to
the right, Y down; pixel ``(i, j)`` (column, row) has its centre at
``(X, Y) = (i + 0.5, j + 0.5)``. A pinhole camera maps ``(X, Y)`` to the
*unnormalised* direction

    d(X, Y) = forward + (X - W/2 + shift_x) * p * right - (Y - H/2 + shift_y) * p * up,

with ``p = 2 tan(fov/2) / H`` image-plane units per pixel at unit distance, so
``dd/dX = p * right`` and ``dd/dY = -p * up`` are constant vectors.

Ray differentials are exact: for a hit ``P = o + t d`` on a surface with normal ``n``
the constraint ``n . dP = 0`` gives ``dt/dX = -t (n . d_X) / (n . d)`` and hence

    dP/dX = t * (d_X - d * (n . d_X) / (n . d)),

which is then pushed through the analytic gradient of each primitive's surface
parameters ``(a, b)``. No finite differences anywhere. Texture coordinates are
``(s, t) = uv_offset + uv_scale * (a, b)``; the per-texture Jacobian in level-0
texels is ``J = diag(W, H) @ d(s, t)/d(X, Y)``.

A ray parallel to an infinite plane meets it at the horizon: it counts as a hit at
distance +inf whose coordinates and Jacobian are non-finite, i.e. an *invalid* pixel
(painted background and counted), never a NaN in an image.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fourtex._kernels import raycast

__all__ = [
    "Camera",
    "Plane",
    "Box",
    "Sphere",
    "Hits",
    "miss_hits",
    "rotation_matrix",
    "trace",
    "trace_layers",
    "PackedScene",
    "pack_primitives",
    "cast",
    "hits_at",
    "exact_st",
    "surface_differentials",
]

_TWO_PI = 2.0 * math.pi


def _vec3(v, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be 3 finite numbers, got {v!r}")
    return a


def _vec2(v, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    if a.ndim == 0:
        a = np.array([a, a], dtype=np.float64)
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite number or 2 finite numbers, got {v!r}")
    return a


def rotation_matrix(degrees) -> np.ndarray:
    """Rotation by Euler angles ``(rx, ry, rz)`` in degrees, applied about x, then y, then z.

    Returns ``R = Rz @ Ry @ Rx`` (3, 3); local vectors map to world as ``R @ v``.
    """
    rx, ry, rz = np.radians(_vec3(degrees, "rotate"))
    cx, sx, cy, sy, cz, sz = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry), np.cos(rz), np.sin(rz)
    mx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    my = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    mz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return mz @ my @ mx


# --------------------------------------------------------------------------- camera


@dataclass(frozen=True)
class Camera:
    """Pinhole camera with an orthonormal frame.

    Attributes
    ----------
    position : ndarray (3,)
    forward, right, up : ndarray (3,)
        Orthonormal, right-handed viewing frame (``right = forward x up``).
    fov : float
        Vertical field of view in degrees, in (0, 180).
    width, height : int
        Image size in pixels.
    shift : ndarray (2,)
        Sub-pixel shift of the sample positions in pixels (a lens shift); frame ``f``
        of a pan uses ``shift = f / F * direction``. The image content moves by ``-shift``.
    """

    position: np.ndarray
    forward: np.ndarray
    right: np.ndarray
    up: np.ndarray
    fov: float
    width: int
    height: int
    shift: np.ndarray = field(default_factory=lambda: np.zeros(2))

    @classmethod
    def look_at(cls, position, look_at, up=(0.0, 1.0, 0.0), fov=45.0, size=(512, 512), shift=(0.0, 0.0)):
        """Build a camera at ``position`` looking at ``look_at``.

        Raises
        ------
        ValueError
            Coincident position and target, ``up`` parallel to the view direction,
            fov outside (0, 180) or a size below 1.
        """
        pos = _vec3(position, "position")
        fwd = _vec3(look_at, "look_at") - pos
        n = np.linalg.norm(fwd)
        if not n > 0:
            raise ValueError("look_at must differ from position")
        fwd = fwd / n
        upv = _vec3(up, "up")
        right = np.cross(fwd, upv)
        rn = np.linalg.norm(right)
        # |f x u| = |u| sin(angle): a relative 1e-9 means up is parallel to the view.
        if not rn > 1e-9 * max(np.linalg.norm(upv), 1e-300):
            raise ValueError("up must not be parallel to the view direction")
        right = right / rn
        true_up = np.cross(right, fwd)
        fov = float(fov)
        if not 0.0 < fov < 180.0:
            raise ValueError(f"fov must be in (0, 180) degrees, got {fov}")
        w, h = (int(size[0]), int(size[1]))
        if w < 1 or h < 1:
            raise ValueError(f"size must be at least 1x1, got {size!r}")
        return cls(pos, fwd, right, true_up, fov, w, h, _vec2(shift, "shift"))

    @property
    def pixel_scale(self) -> float:
        """Image-plane units per pixel at unit distance, ``2 tan(fov/2) / H``."""
        return 2.0 * math.tan(math.radians(self.fov) / 2.0) / self.height

    @property
    def d_dX(self) -> np.ndarray:
        """Derivative of the (unnormalised) ray direction with respect to X, (3,)."""
        return self.pixel_scale * self.right

    @property
    def d_dY(self) -> np.ndarray:
        """Derivative of the (unnormalised) ray direction with respect to Y, (3,)."""
        return -self.pixel_scale * self.up

    def directions(self, X, Y) -> np.ndarray:
        """Unnormalised ray directions for screen points, shape ``X.shape + (3,)``."""
        X = np.asarray(X, dtype=np.float64)
        Y = np.asarray(Y, dtype=np.float64)
        p = self.pixel_scale
        x = (X - 0.5 * self.width + self.shift[0]) * p
        y = (Y - 0.5 * self.height + self.shift[1]) * p
        return self.forward + x[..., None] * self.right - y[..., None] * self.up

    def pixel_centers(self) -> tuple[np.ndarray, np.ndarray]:
        """Screen coordinates of all pixel centres, row-major, each shape (H*W,)."""
        j, i = np.divmod(np.arange(self.width * self.height), self.width)
        return i + 0.5, j + 0.5

    def project(self, points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Screen coordinates ``(X, Y)`` and view depth of world points (..., 3).

        The inverse of :meth:`directions` (depth along ``forward``; points behind the
        camera get a negative depth and meaningless X, Y).
        """
        rel = np.asarray(points, dtype=np.float64) - self.position
        z = rel @ self.forward
        p = self.pixel_scale
        X = (rel @ self.right) / (z * p) + 0.5 * self.width - self.shift[0]
        Y = -(rel @ self.up) / (z * p) + 0.5 * self.height - self.shift[1]
        return X, Y, z


# --------------------------------------------------------------------------- primitives


def _dot(a, b):
    return np.einsum("...k,...k->...", a, b)


class _Primitive:
    """Shared uv transform; subclasses give intersect / extended / param."""

    uv_scale: np.ndarray
    uv_offset: np.ndarray

    def st(self, ab: np.ndarray) -> np.ndarray:
        return self.uv_offset + self.uv_scale * ab

    def dst(self, dab: np.ndarray) -> np.ndarray:
        return self.uv_scale[:, None] * dab

    def _check_uv(self) -> None:
        """Validate and store ``uv_scale`` and ``uv_offset`` (frozen dataclass fields)."""
        object.__setattr__(self, "uv_scale", _vec2(self.uv_scale, "uv_scale"))
        object.__setattr__(self, "uv_offset", _vec2(self.uv_offset, "uv_offset"))

    def _check_pose(self) -> None:
        """Validate and store ``rotate`` and the uv transform; set ``R = rotation_matrix(rotate)``."""
        object.__setattr__(self, "rotate", _vec3(self.rotate, "rotate"))
        self._check_uv()
        object.__setattr__(self, "R", rotation_matrix(self.rotate))


@dataclass(frozen=True, eq=False)
class Plane(_Primitive):
    """A parallelogram ``P = origin + a * edge_u + b * edge_v``, ``(a, b)`` in [0, 1]^2.

    With ``infinite=True`` the whole plane (any ``a, b``). Texture ``s`` runs along
    ``edge_u`` and ``t`` along ``edge_v`` (so ``t`` should point "down" the texture).
    The plane is two-sided.
    """

    origin: np.ndarray
    edge_u: np.ndarray
    edge_v: np.ndarray
    infinite: bool = False
    uv_scale: np.ndarray = field(default_factory=lambda: np.ones(2))
    uv_offset: np.ndarray = field(default_factory=lambda: np.zeros(2))

    def __post_init__(self):
        for name in ("origin", "edge_u", "edge_v"):
            object.__setattr__(self, name, _vec3(getattr(self, name), name))
        self._check_uv()
        n = np.cross(self.edge_u, self.edge_v)
        nn = _dot(n, n)
        scale = _dot(self.edge_u, self.edge_u) * _dot(self.edge_v, self.edge_v)
        if not nn > 1e-24 * scale or not scale > 0:
            raise ValueError("edge_u and edge_v must be non-zero and not parallel")
        object.__setattr__(self, "normal", n / math.sqrt(nn))
        # Dual vectors: a = (P - O) . A, b = (P - O) . B for P in the plane.
        object.__setattr__(self, "_A", np.cross(self.edge_v, n) / nn)
        object.__setattr__(self, "_B", np.cross(n, self.edge_u) / nn)

    faces = 1

    def intersect(self, o, d, t_min=0.0):
        """Ray hits: ``(hit (N,) bool, dist (N,), face (N,) int8)``; dist is +inf on a miss."""
        n = self.normal
        denom = d @ n
        num = float((self.origin - o) @ n)
        with np.errstate(divide="ignore", invalid="ignore"):
            dist = num / denom
        parallel = denom == 0.0
        hit = (dist > t_min) & ~parallel
        if not self.infinite:
            with np.errstate(invalid="ignore", over="ignore"):
                rel = (o - self.origin) + dist[:, None] * d
                a = rel @ self._A
                b = rel @ self._B
            hit &= (a >= 0.0) & (a <= 1.0) & (b >= 0.0) & (b <= 1.0)
        elif num != 0.0:
            # A parallel ray meets an infinite plane at the horizon: an (invalid) hit at +inf.
            hit |= parallel
            dist = np.where(parallel, np.inf, dist)
        dist = np.where(hit, dist, np.inf)
        return hit, dist, np.zeros(d.shape[0], dtype=np.int8)

    def extended(self, o, d, face):
        """Distance to the (unbounded) surface of ``face``, NaN/inf where there is none."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return ((self.origin - o) @ self.normal) / (d @ self.normal)

    def param(self, P, face):
        """Surface parameters, their gradient and the normal at world points P (N, 3).

        Returns ``ab (N, 2)``, ``G (N, 2, 3)`` with ``G[:, i] = grad_P ab_i``, ``n (N, 3)``.
        """
        rel = P - self.origin
        ab = np.stack([rel @ self._A, rel @ self._B], axis=-1)
        G = np.broadcast_to(np.stack([self._A, self._B]), (P.shape[0], 2, 3))
        return ab, G, np.broadcast_to(self.normal, P.shape)


# Box faces: index 2*axis + (0 for the + side, 1 for the - side). For each face the
# local gradients (in units of 1/(2h)) and offsets of a and b, chosen so that a face
# seen from outside with +y up (top face: seen from +z) shows the texture upright:
# s to the viewer's right, t downwards.
#                       axis, sign, (a: coord, sign), (b: coord, sign)
_BOX_FACES = (
    (0, +1, (2, -1), (1, -1)),  # +X: a along -z, b along -y
    (0, -1, (2, +1), (1, -1)),  # -X: a along +z
    (1, +1, (0, +1), (2, +1)),  # +Y (top): a along +x, b along +z (towards a +z viewer)
    (1, -1, (0, +1), (2, -1)),  # -Y (bottom)
    (2, +1, (0, +1), (1, -1)),  # +Z: a along +x, b along -y
    (2, -1, (0, -1), (1, -1)),  # -Z: a along -x
)


@dataclass(frozen=True, eq=False)
class Box(_Primitive):
    """An oriented box: centre, full edge lengths ``size`` (3,), rotation ``rotate`` (degrees).

    Every face carries the whole texture ``(a, b)`` in [0, 1]^2 (see ``_BOX_FACES`` for
    the orientation). A camera inside the box sees the inner faces.
    """

    center: np.ndarray
    size: np.ndarray
    rotate: np.ndarray = field(default_factory=lambda: np.zeros(3))
    uv_scale: np.ndarray = field(default_factory=lambda: np.ones(2))
    uv_offset: np.ndarray = field(default_factory=lambda: np.zeros(2))

    faces = 6

    def __post_init__(self):
        object.__setattr__(self, "center", _vec3(self.center, "center"))
        size = np.asarray(self.size, dtype=np.float64)
        if size.ndim == 0:
            size = np.full(3, float(size))
        size = _vec3(size, "size")
        if not np.all(size > 0):
            raise ValueError(f"box size must be positive, got {size}")
        object.__setattr__(self, "size", size)
        self._check_pose()
        object.__setattr__(self, "half", 0.5 * size)

    def _local(self, o, d):
        return (o - self.center) @ self.R, d @ self.R  # R^T applied to row vectors

    def intersect(self, o, d, t_min=0.0):
        ol, dl = self._local(o, d)
        n = d.shape[0]
        lo = np.empty((n, 3))
        hi = np.empty((n, 3))
        with np.errstate(divide="ignore", invalid="ignore"):
            for k in range(3):
                h = self.half[k]
                zero = dl[:, k] == 0.0
                t1 = (-h - ol[k]) / dl[:, k]
                t2 = (h - ol[k]) / dl[:, k]
                inside = abs(ol[k]) <= h
                # A ray parallel to a slab is either always inside it or never.
                lo[:, k] = np.where(zero, -np.inf if inside else np.inf, np.minimum(t1, t2))
                hi[:, k] = np.where(zero, np.inf if inside else -np.inf, np.maximum(t1, t2))
        t_near = lo.max(axis=1)
        t_far = hi.min(axis=1)
        hit = (t_near <= t_far) & (t_far > t_min)
        entering = t_near > t_min
        dist = np.where(entering, t_near, t_far)
        axis = np.where(entering, lo.argmax(axis=1), hi.argmin(axis=1))
        dax = dl[np.arange(n), axis]
        # Entering through the + face means travelling towards -axis; leaving, towards +axis.
        plus = np.where(entering, dax < 0, dax > 0)
        face = (2 * axis + np.where(plus, 0, 1)).astype(np.int8)
        dist = np.where(hit, dist, np.inf)
        return hit, dist, face

    def extended(self, o, d, face):
        ol, dl = self._local(o, d)
        axis = face.astype(np.intp) // 2
        sign = np.where(face % 2 == 0, 1.0, -1.0)
        idx = np.arange(d.shape[0])
        with np.errstate(divide="ignore", invalid="ignore"):
            return (sign * self.half[axis] - ol[axis]) / dl[idx, axis]

    def param(self, P, face):
        p = (P - self.center) @ self.R
        n = P.shape[0]
        ab = np.empty((n, 2))
        G = np.zeros((n, 2, 3))
        normal = np.empty((n, 3))
        face = np.asarray(face)
        for f, (axis, sgn, (ca, sa), (cb, sb)) in enumerate(_BOX_FACES):
            m = face == f
            if not m.any():
                continue
            ga = np.zeros(3)
            ga[ca] = sa / (2 * self.half[ca])
            gb = np.zeros(3)
            gb[cb] = sb / (2 * self.half[cb])
            ab[m, 0] = p[m] @ ga + 0.5
            ab[m, 1] = p[m] @ gb + 0.5
            # Local gradient g maps to world as R @ g (p = R^T (P - c)).
            G[m, 0] = self.R @ ga
            G[m, 1] = self.R @ gb
            e = np.zeros(3)
            e[axis] = sgn
            normal[m] = self.R @ e
        return ab, G, normal


@dataclass(frozen=True, eq=False)
class Sphere(_Primitive):
    """A sphere with a latitude-longitude parametrisation in its rotated local frame.

    Local pole axis +y. ``a = atan2(x, z) / (2 pi) + 0.5`` (seam at the back, -z; ``a``
    grows to the right seen from +z), ``b = polar angle / pi`` (0 at the north pole, so
    the texture is upright). The poles themselves have a singular Jacobian (invalid).
    """

    center: np.ndarray
    radius: float
    rotate: np.ndarray = field(default_factory=lambda: np.zeros(3))
    uv_scale: np.ndarray = field(default_factory=lambda: np.ones(2))
    uv_offset: np.ndarray = field(default_factory=lambda: np.zeros(2))

    faces = 1

    def __post_init__(self):
        object.__setattr__(self, "center", _vec3(self.center, "center"))
        r = float(self.radius)
        if not (r > 0 and math.isfinite(r)):
            raise ValueError(f"sphere radius must be positive and finite, got {self.radius!r}")
        object.__setattr__(self, "radius", r)
        self._check_pose()

    def _roots(self, o, d):
        oc = o - self.center
        a = _dot(d, d)
        b = d @ oc  # half of the usual b
        # Discriminant from the perpendicular distance (Ray Tracing Gems ch. 7): avoids
        # the cancellation in b^2 - a c for distant or small spheres.
        perp = oc - (b / a)[:, None] * d
        disc = a * (self.radius**2 - _dot(perp, perp))
        c = oc @ oc - self.radius**2
        with np.errstate(invalid="ignore", divide="ignore"):
            # Stable roots c/q and q/a of a t^2 + 2 b t + c (no subtraction of near-equals).
            q = -b - np.copysign(np.sqrt(disc), b)
            r0 = c / q
            r1 = q / a
        return np.fmin(r0, r1), np.fmax(r0, r1), disc >= 0

    def intersect(self, o, d, t_min=0.0):
        t0, t1, real = self._roots(o, d)
        dist = np.where(t0 > t_min, t0, t1)
        hit = real & (dist > t_min)
        dist = np.where(hit, dist, np.inf)
        return hit, dist, np.zeros(d.shape[0], dtype=np.int8)

    def extended(self, o, d, face):
        t0, t1, real = self._roots(o, d)
        dist = np.where(t0 > 0, t0, t1)
        return np.where(real & (dist > 0), dist, np.nan)

    def param(self, P, face):
        rel = P - self.center
        p = (rel @ self.R) / self.radius
        x, y, z = p[:, 0], p[:, 1], p[:, 2]
        rho2 = x * x + z * z
        rho = np.sqrt(rho2)
        r2 = rho2 + y * y
        ab = np.stack([np.arctan2(x, z) / _TWO_PI + 0.5, np.arctan2(rho, y) / math.pi], axis=-1)
        gl = np.empty((P.shape[0], 2, 3))
        with np.errstate(divide="ignore", invalid="ignore"):
            # d atan2(x, z) = (z dx - x dz) / rho^2 ;  d atan2(rho, y) = (y drho - rho dy) / r^2.
            gl[:, 0, 0] = z / (_TWO_PI * rho2)
            gl[:, 0, 1] = 0.0
            gl[:, 0, 2] = -x / (_TWO_PI * rho2)
            gl[:, 1, 0] = x * y / (rho * r2 * math.pi)
            gl[:, 1, 1] = -rho / (r2 * math.pi)
            gl[:, 1, 2] = z * y / (rho * r2 * math.pi)
        # p = R^T rel / r, so grad_P = (R @ grad_p) / r; with row vectors: gl @ R^T / r.
        G = (gl @ self.R.T) / self.radius
        normal = rel / np.linalg.norm(rel, axis=-1, keepdims=True)
        return ab, G, normal


# --------------------------------------------------------------------------- tracing


def surface_differentials(prim, o, d, dist, face, d_dX, d_dY):
    """Exact texture coordinates and their screen derivatives at ray hits.

    Parameters
    ----------
    prim : Plane, Box or Sphere
    o : ndarray (3,)
        Ray origin (the camera position).
    d : ndarray (N, 3)
        Unnormalised ray directions.
    dist : ndarray (N,)
        Ray parameters of the hits (``P = o + dist * d``).
    face : ndarray (N,) int
    d_dX, d_dY : ndarray (3,)
        Derivatives of ``d`` with respect to the screen coordinates.

    Returns
    -------
    st : ndarray (N, 2)
        Normalised texture coordinates ``(s, t)`` (uv_scale and uv_offset applied).
    dst : ndarray (N, 2, 2)
        ``[[ds/dX, ds/dY], [dt/dX, dt/dY]]`` per pixel (normalised units per pixel).
    position, normal : ndarray (N, 3)
    """
    with np.errstate(all="ignore"):
        P = o + dist[:, None] * d
        ab, G, n = prim.param(P, face)
        nd = _dot(n, d)
        dab = np.empty((d.shape[0], 2, 2))
        for col, dd in enumerate((d_dX, d_dY)):
            # dP/dX = t (d_X - d (n . d_X) / (n . d)): stays on the surface (n . dP = 0).
            dP = dist[:, None] * (dd - d * ((n @ dd) / nd)[:, None])
            dab[:, :, col] = np.einsum("nik,nk->ni", G, dP)
        return prim.st(ab), prim.dst(dab), P, n


@dataclass
class Hits:
    """Per-sample result of :func:`trace` (flat arrays of length N).

    Attributes
    ----------
    obj : ndarray (N,) int32
        Index of the nearest primitive hit, -1 for a miss.
    face : ndarray (N,) int8
        Face of that primitive (box: 0..5 = +X, -X, +Y, -Y, +Z, -Z; others 0).
    dist : ndarray (N,)
        Ray parameter of the hit (unnormalised direction), +inf on a miss.
    st : ndarray (N, 2)
        Normalised texture coordinates; NaN on a miss.
    dst : ndarray (N, 2, 2)
        ``d(s, t)/d(X, Y)`` in normalised units per pixel; NaN on a miss.
    position, normal : ndarray (N, 3)
        World hit point and unit geometric normal; NaN on a miss.
    valid : ndarray (N,) bool
        A hit whose st and dst are all finite.
    """

    obj: np.ndarray
    face: np.ndarray
    dist: np.ndarray
    st: np.ndarray
    dst: np.ndarray
    position: np.ndarray
    normal: np.ndarray
    valid: np.ndarray

    @property
    def invalid(self) -> np.ndarray:
        """Hits whose coordinates or Jacobian are non-finite (horizon, poles, overflow)."""
        return (self.obj >= 0) & ~self.valid


def trace(camera: Camera, primitives, X, Y, *, t_min=0.0, chunk=1 << 16) -> Hits:
    """Cast primary rays through screen points and shade nothing: geometry only.

    Parameters
    ----------
    camera : Camera
    primitives : sequence of Plane, Box, Sphere
    X, Y : array_like (N,)
        Screen coordinates in pixels (pixel centres are at ``i + 0.5``).
    t_min : float or ndarray (N,)
        Only hits with ``dist > t_min`` count (depth peeling passes the previous layer).
    chunk : int
        Samples processed at a time (bounds temporary memory).

    Returns
    -------
    Hits
    """
    X = np.asarray(X, dtype=np.float64).ravel()
    Y = np.asarray(Y, dtype=np.float64).ravel()
    if X.shape != Y.shape:
        raise ValueError(f"X and Y must have the same shape, got {X.shape} and {Y.shape}")
    n = X.shape[0]
    t_min = np.broadcast_to(np.asarray(t_min, dtype=np.float64), (n,))
    out = miss_hits(n)
    o = camera.position
    dX, dY = camera.d_dX, camera.d_dY
    for lo in range(0, n, max(1, int(chunk))):
        sl = slice(lo, min(n, lo + chunk))
        d = camera.directions(X[sl], Y[sl])
        best = np.full(d.shape[0], np.inf)
        obj = np.full(d.shape[0], -1, dtype=np.int32)
        face = np.zeros(d.shape[0], dtype=np.int8)
        tm = t_min[sl]
        for k, prim in enumerate(primitives):
            hit, dist, f = prim.intersect(o, d, tm)
            # '<=' lets a horizon hit (+inf) register when nothing nearer was hit;
            # ties keep the earlier object.
            closer = hit & ((dist < best) | ((obj < 0) & (dist <= best)))
            best = np.where(closer, dist, best)
            obj = np.where(closer, k, obj)
            face = np.where(closer, f, face)
        out.obj[sl], out.face[sl], out.dist[sl] = obj, face, best
        for k, prim in enumerate(primitives):
            m = np.flatnonzero(obj == k)
            if m.size == 0:
                continue
            st, dst, P, nrm = surface_differentials(prim, o, d[m], best[m], face[m], dX, dY)
            g = lo + m
            out.st[g], out.dst[g], out.position[g], out.normal[g] = st, dst, P, nrm
    with np.errstate(invalid="ignore"):
        out.valid = (out.obj >= 0) & np.isfinite(out.st).all(axis=1) & np.isfinite(out.dst).all(axis=(1, 2))
    return out


def miss_hits(n: int) -> Hits:
    """``n`` rows that meet no surface (``obj = -1``, ``dist = +inf``, NaN coordinates)."""
    return Hits(
        obj=np.full(n, -1, dtype=np.int32),
        face=np.zeros(n, dtype=np.int8),
        dist=np.full(n, np.inf),
        st=np.full((n, 2), np.nan),
        dst=np.full((n, 2, 2), np.nan),
        position=np.full((n, 3), np.nan),
        normal=np.full((n, 3), np.nan),
        valid=np.zeros(n, dtype=bool),
    )


@dataclass(frozen=True)
class PackedScene:
    """Primitives packed for the compiled ray caster (:mod:`fourtex._kernels.raycast`).

    Attributes
    ----------
    kind : ndarray (P,) int64
        0 plane, 1 box, 2 sphere.
    params : ndarray (P, 16)
    """

    kind: np.ndarray
    params: np.ndarray

    def __len__(self) -> int:
        return int(self.kind.shape[0])


def pack_primitives(primitives) -> PackedScene:
    """Pack Plane / Box / Sphere objects for :func:`cast` (ValueError for anything else)."""
    kind = np.zeros(len(primitives), dtype=np.int64)
    prm = np.zeros((len(primitives), raycast.PARAMS))
    for i, p in enumerate(primitives):
        if isinstance(p, Plane):
            kind[i] = raycast.PLANE
            prm[i, 0:3], prm[i, 3:6], prm[i, 6:9], prm[i, 9:12] = p.origin, p.normal, p._A, p._B
            prm[i, 12] = 1.0 if p.infinite else 0.0
        elif isinstance(p, Box):
            kind[i] = raycast.BOX
            prm[i, 0:3], prm[i, 3:12], prm[i, 12:15] = p.center, p.R.ravel(), p.half
        elif isinstance(p, Sphere):
            kind[i] = raycast.SPHERE
            prm[i, 0:3], prm[i, 3] = p.center, p.radius
        else:
            raise ValueError(f"cannot pack primitive {p!r} (Plane, Box or Sphere)")
    return PackedScene(kind, prm)


def cast(packed: PackedScene, origins, directions, *, layers: int = 1, workers: int | None = None):
    """The first ``layers`` front surfaces of many rays: ``(obj, face, dist)`` each (N, layers).

    The compiled counterpart of the primitives' ``intersect`` (see :func:`trace_layers`
    for the ordering); ``origins`` is one (3,) point or (N, 3), ``directions`` (N, 3).
    ``obj`` is -1 and ``dist`` +inf beyond a ray's last surface.
    """
    return raycast.cast(packed.kind, packed.params, origins, directions, layers=layers, workers=workers)


def hits_at(primitives, origins, directions, obj, face, dist, d_dX, d_dY) -> Hits:
    """Exact coordinates and differentials of rays whose surface and distance are known.

    ``origins`` (3,) or (N, 3); ``directions`` (N, 3); ``obj``, ``face``, ``dist`` (N,)
    (``obj = -1``: no surface). Completes what :func:`cast` finds into :class:`Hits`.
    """
    n = obj.shape[0]
    h = miss_hits(n)
    h.obj[:], h.face[:], h.dist[:] = obj, face, dist
    o = np.asarray(origins, dtype=np.float64)
    for k, prim in enumerate(primitives):
        m = np.flatnonzero(obj == k)
        if m.size == 0:
            continue
        om = o if o.ndim == 1 else o[m]
        st, dst, P, nrm = surface_differentials(prim, om, directions[m], h.dist[m], h.face[m], d_dX, d_dY)
        h.st[m], h.dst[m], h.position[m], h.normal[m] = st, dst, P, nrm
    with np.errstate(invalid="ignore"):
        h.valid = (h.obj >= 0) & np.isfinite(h.st).all(axis=1) & np.isfinite(h.dst).all(axis=(1, 2))
    return h


def trace_layers(camera: Camera, primitives, X, Y, *, layers: int, first: Hits | None = None,
                 differentials: bool = True, packed: PackedScene | None = None,
                 workers: int | None = None) -> list[Hits]:
    """The first ``layers`` surfaces along each primary ray: depth peeling, front faces only.

    Every primitive is convex, so a ray meets its visible (front) surface at most once:
    the hit ``intersect`` returns (the entry point, or the exit point of a camera
    inside a box or sphere). A closed primitive's far side is hidden behind its near
    side from every viewpoint outside it, so peeling skips it, as back-face culling
    does for a rasteriser. Layer ``k`` is the ``k``-th nearest of those hits; ties keep
    the earlier object, and a horizon hit (+inf) counts after every finite one.

    Layer 0 is :func:`trace` itself (or ``first``, its result for these rays), bit for
    bit. The deeper layers come from the compiled caster (:func:`cast`): the same
    surfaces as the numpy intersections, distances to the rounding of a dot product.

    Parameters
    ----------
    camera : Camera
    primitives : sequence of Plane, Box, Sphere
    X, Y : array_like (N,)
        Screen coordinates in pixels.
    layers : int
        Surfaces kept per ray, >= 1.
    first : Hits, optional
        Layer 0 already traced (``trace(camera, primitives, X, Y)``).
    differentials : bool
        Compute texture coordinates and differentials of the deeper layers (else only
        ``obj``, ``face``, ``dist``; the other fields are read-only NaN / False views).
    packed : PackedScene, optional
        ``primitives`` packed (built if not given).
    workers : int, optional
        Threads of the caster; the result is the same for any number.

    Returns
    -------
    list of Hits
        ``layers`` entries, nearest first; a ray with fewer surfaces has ``obj = -1``
        in the deeper layers.
    """
    layers = int(layers)
    if layers < 1:
        raise ValueError(f"layers must be >= 1, got {layers}")
    X = np.asarray(X, dtype=np.float64).ravel()
    Y = np.asarray(Y, dtype=np.float64).ravel()
    if X.shape != Y.shape:
        raise ValueError(f"X and Y must have the same shape, got {X.shape} and {Y.shape}")
    n = X.shape[0]
    h0 = first if first is not None else trace(camera, primitives, X, Y)
    if h0.obj.shape[0] != n:
        raise ValueError(f"first must have {n} rows, got {h0.obj.shape[0]}")
    out = [h0]
    if layers == 1:
        return out
    packed = packed if packed is not None else pack_primitives(primitives)
    d = camera.directions(X, Y)
    obj, face, dist = cast(packed, camera.position, d, layers=layers, workers=workers)
    # Drop layer 0's primitive from the caster's list (where the two disagree at an
    # exact tie, drop the caster's last entry instead); nothing lies beyond a miss.
    match = obj == h0.obj[:, None]
    col = np.where(match, layers, np.arange(layers)[None, :])
    keep = np.argsort(col, axis=1, kind="stable")[:, : layers - 1]
    rows = np.arange(n)[:, None]
    obj, face, dist = obj[rows, keep], face[rows, keep], dist[rows, keep]
    miss = h0.obj < 0
    obj[miss], dist[miss] = -1, np.inf
    for k in range(layers - 1):
        if differentials:
            out.append(hits_at(primitives, camera.position, d, obj[:, k], face[:, k], dist[:, k],
                               camera.d_dX, camera.d_dY))
        else:
            # Read-only NaN views: no memory for what was not asked for.
            out.append(Hits(obj[:, k].copy(), face[:, k].copy(), dist[:, k].copy(),
                            np.broadcast_to(np.nan, (n, 2)), np.broadcast_to(np.nan, (n, 2, 2)),
                            np.broadcast_to(np.nan, (n, 3)), np.broadcast_to(np.nan, (n, 3)),
                            np.broadcast_to(False, (n,))))
    return out


def exact_st(camera: Camera, prim, pixel_xy, offsets, face=None) -> tuple[np.ndarray, np.ndarray]:
    """Texture coordinates of exact rays through ``pixel_xy + offsets`` on one primitive.

    This is what the reference filter's exact-ray option needs to measure the affine
    (Jacobian) approximation itself: the rays are intersected with the *extended*
    surface of the face hit at the pixel centre (a box face's whole plane, a plane
    without its bounds), so a footprint straddling an edge stays on one face, and
    occlusion by other objects is ignored.

    Parameters
    ----------
    camera : Camera
    prim : Plane, Box or Sphere
    pixel_xy : ndarray (N, 2)
        Screen coordinates of the pixel centres.
    offsets : ndarray (N, M, 2)
        Screen-space offsets in pixels of the M sample rays of each pixel.
    face : ndarray (N,) int, optional
        Face per pixel; default: traced from the pixel centres (faces of missed
        centres default to 0).

    Returns
    -------
    s, t : ndarray (N, M)
        Normalised texture coordinates; NaN where a ray misses the surface (only a
        sphere can be missed) or meets it behind the camera.
    """
    pixel_xy = np.asarray(pixel_xy, dtype=np.float64)
    offsets = np.asarray(offsets, dtype=np.float64)
    if pixel_xy.ndim != 2 or pixel_xy.shape[1] != 2:
        raise ValueError(f"pixel_xy must have shape (N, 2), got {pixel_xy.shape}")
    n = pixel_xy.shape[0]
    if offsets.ndim != 3 or offsets.shape[0] != n or offsets.shape[2] != 2:
        raise ValueError(f"offsets must have shape ({n}, M, 2), got {offsets.shape}")
    m = offsets.shape[1]
    if face is None:
        _, _, face = prim.intersect(camera.position, camera.directions(pixel_xy[:, 0], pixel_xy[:, 1]))
    face = np.broadcast_to(np.asarray(face, dtype=np.int8), (n,))
    pts = (pixel_xy[:, None, :] + offsets).reshape(-1, 2)
    f = np.repeat(face, m)
    d = camera.directions(pts[:, 0], pts[:, 1])
    dist = prim.extended(camera.position, d, f)
    with np.errstate(all="ignore"):
        dist = np.where(dist > 0, dist, np.nan)
        P = camera.position + dist[:, None] * d
        ab, _, _ = prim.param(P, f)
        st = prim.st(ab)
    return st[:, 0].reshape(n, m), st[:, 1].reshape(n, m)


def tangent_frames(primitive, position, face, view):
    """Tangent frames and view vectors at hit points.

    Parameters
    ----------
    primitive : Plane, Box or Sphere
    position : ndarray (N, 3)
        World hit points.
    face : ndarray (N,)
    view : ndarray (N, 3)
        Unit vectors from the hit points towards the camera.

    Returns
    -------
    T, B, N : ndarray (N, 3)
        Unit ``dP/ds``, unit ``-dP/dt`` made orthogonal to T, and ``T x B`` — all flipped
        (the whole frame) when the viewer is on the other side, so ``N . view >= 0``.
        Rows where the frame is degenerate (poles) fall back to the geometric normal.
    """
    ab, G, n = primitive.param(np.asarray(position, np.float64), np.asarray(face))
    M = np.stack([G[:, 0], G[:, 1], n], axis=1)  # rows: grad a, grad b, normal
    with np.errstate(all="ignore"):
        Minv = np.linalg.inv(np.where(np.isfinite(M), M, 0.0) + 0.0)
    # Columns of M^-1: dP/da and dP/db (tangent: n . dP/da = 0), then the normal.
    sc = primitive.uv_scale
    dPds = Minv[:, :, 0] / sc[0]
    dPdt = Minv[:, :, 1] / sc[1]
    with np.errstate(all="ignore"):
        T = dPds / np.linalg.norm(dPds, axis=1, keepdims=True)
        B = -dPdt
        B = B - np.einsum("nk,nk->n", B, T)[:, None] * T
        B = B / np.linalg.norm(B, axis=1, keepdims=True)
        N = np.cross(T, B)
    bad = ~(np.isfinite(T).all(1) & np.isfinite(B).all(1) & np.isfinite(N).all(1))
    if bad.any():
        # Fall back to any frame around the geometric normal.
        nn = n[bad]
        a = np.where(np.abs(nn[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
        t = np.cross(a, nn)
        t /= np.linalg.norm(t, axis=1, keepdims=True)
        T[bad], B[bad], N[bad] = t, np.cross(nn, t), nn
    flip = np.einsum("nk,nk->n", N, view) < 0
    sgn = np.where(flip, -1.0, 1.0)[:, None]
    return T * sgn, B * sgn, N * sgn
