"""A compiled ray caster over analytic primitives: which surfaces a ray meets, and where.

Depth of field casts millions of rays that need only *which* surfaces they meet
(the depth-peeled layers, the sub-pixel coverage rays, the lens rays of the
reference); :func:`cast` answers that in a compiled loop over primitives packed as
arrays (``fourtex.preview.geometry.pack_primitives`` packs them). It mirrors the numpy
intersection code of :mod:`fourtex.preview.geometry` operation for operation (the same
slab test, the same stable sphere roots, the same horizon rule for infinite planes,
front faces only), so both agree on every ray up to the rounding of a dot product.

Packed layout, ``params[p]`` (16 floats): plane ``origin (0:3), normal (3:6), dual
vectors A (6:9), B (9:12), infinite (12)``; box ``center (0:3), R row-major (3:12),
half sizes (12:15)``; sphere ``center (0:3), radius (3)``. ``kind``: 0 plane, 1 box, 2 sphere.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from fourtex._kernels.threads import for_row_blocks

__all__ = ["PLANE", "BOX", "SPHERE", "PARAMS", "cast"]

PLANE, BOX, SPHERE = 0, 1, 2
#: Floats per packed primitive.
PARAMS = 16


@njit(cache=True, nogil=True)
def _plane(q, ox, oy, oz, dx, dy, dz):
    nx, ny, nz = q[3], q[4], q[5]
    denom = dx * nx + dy * ny + dz * nz
    num = (q[0] - ox) * nx + (q[1] - oy) * ny + (q[2] - oz) * nz
    parallel = denom == 0.0
    if parallel:
        # A parallel ray meets an infinite plane at the horizon (an invalid hit at +inf).
        if q[12] != 0.0 and num != 0.0:
            return True, np.inf
        return False, np.inf
    dist = num / denom
    if not dist > 0.0:
        return False, np.inf
    if q[12] == 0.0:
        rx = (ox - q[0]) + dist * dx
        ry = (oy - q[1]) + dist * dy
        rz = (oz - q[2]) + dist * dz
        a = rx * q[6] + ry * q[7] + rz * q[8]
        b = rx * q[9] + ry * q[10] + rz * q[11]
        if not (a >= 0.0 and a <= 1.0 and b >= 0.0 and b <= 1.0):
            return False, np.inf
    return True, dist


@njit(cache=True, nogil=True)
def _box(q, ox, oy, oz, dx, dy, dz):
    # Local frame: ol = R^T (o - c), dl = R^T d (R row-major in q[3:12]).
    rx, ry, rz = ox - q[0], oy - q[1], oz - q[2]
    t_near = -np.inf
    t_far = np.inf
    ax_near = 0
    ax_far = 0
    d_near = 0.0
    d_far = 0.0
    for k in range(3):
        olk = rx * q[3 + k] + ry * q[6 + k] + rz * q[9 + k]
        dlk = dx * q[3 + k] + dy * q[6 + k] + dz * q[9 + k]
        h = q[12 + k]
        if dlk == 0.0:
            inside = abs(olk) <= h
            lo = -np.inf if inside else np.inf
            hi = np.inf if inside else -np.inf
        else:
            t1 = (-h - olk) / dlk
            t2 = (h - olk) / dlk
            lo = min(t1, t2)
            hi = max(t1, t2)
        # First maximum / first minimum, as numpy's argmax / argmin.
        if k == 0 or lo > t_near:
            t_near, ax_near, d_near = lo, k, dlk
        if k == 0 or hi < t_far:
            t_far, ax_far, d_far = hi, k, dlk
    if not (t_near <= t_far and t_far > 0.0):
        return False, np.inf, 0
    if t_near > 0.0:
        plus = d_near < 0.0
        return True, t_near, 2 * ax_near + (0 if plus else 1)
    plus = d_far > 0.0
    return True, t_far, 2 * ax_far + (0 if plus else 1)


@njit(cache=True, nogil=True)
def _sphere(q, ox, oy, oz, dx, dy, dz):
    cx, cy, cz = ox - q[0], oy - q[1], oz - q[2]
    r = q[3]
    a = dx * dx + dy * dy + dz * dz
    b = dx * cx + dy * cy + dz * cz
    f = b / a
    px, py, pz = cx - f * dx, cy - f * dy, cz - f * dz
    disc = a * (r * r - (px * px + py * py + pz * pz))
    if not disc >= 0.0:
        return False, np.inf
    c = (cx * cx + cy * cy + cz * cz) - r * r
    qq = -b - math.copysign(math.sqrt(disc), b)
    r0 = c / qq
    r1 = qq / a
    # fmin / fmax semantics: a NaN root yields the other one.
    if r0 != r0:
        t0 = r1
        t1 = r1
    elif r1 != r1:
        t0 = r0
        t1 = r0
    else:
        t0 = min(r0, r1)
        t1 = max(r0, r1)
    dist = t0 if t0 > 0.0 else t1
    if not dist > 0.0:
        return False, np.inf
    return True, dist


@njit(cache=True, nogil=True)
def _intersect(kind, q, ox, oy, oz, dx, dy, dz):
    """(hit, dist, face) of one ray and one primitive."""
    if kind == 0:
        h, t = _plane(q, ox, oy, oz, dx, dy, dz)
        return h, t, 0
    if kind == 1:
        return _box(q, ox, oy, oz, dx, dy, dz)
    h, t = _sphere(q, ox, oy, oz, dx, dy, dz)
    return h, t, 0


# long: a compiled kernel entry: packed primitives in, three output arrays and a row range;
# bundling them costs a NamedTuple per call from the row-parallel driver.
@njit(cache=True, nogil=True)
def _first_hits_kernel(kind, prm, origins, one_origin, dirs, layers, out_obj, out_face, out_dist, start, stop):
    P = kind.shape[0]
    for i in range(start, stop):
        if one_origin:
            ox, oy, oz = origins[0, 0], origins[0, 1], origins[0, 2]
        else:
            ox, oy, oz = origins[i, 0], origins[i, 1], origins[i, 2]
        dx, dy, dz = dirs[i, 0], dirs[i, 1], dirs[i, 2]
        for m in range(layers):
            out_obj[i, m] = -1
            out_face[i, m] = 0
            out_dist[i, m] = np.inf
        n = 0
        for p in range(P):
            h, t, f = _intersect(kind[p], prm[p], ox, oy, oz, dx, dy, dz)
            if not h:
                continue
            # Insertion into the sorted list; '<' keeps the earlier object on ties,
            # and horizon hits (+inf) land after every finite one.
            j = n if n < layers else layers
            while j > 0 and t < out_dist[i, j - 1]:
                j -= 1
            if j >= layers:
                continue
            last = n if n < layers else layers - 1
            for m in range(last, j, -1):
                out_obj[i, m] = out_obj[i, m - 1]
                out_face[i, m] = out_face[i, m - 1]
                out_dist[i, m] = out_dist[i, m - 1]
            out_obj[i, j] = p
            out_face[i, j] = f
            out_dist[i, j] = t
            if n < layers:
                n += 1


def cast(kind: np.ndarray, params: np.ndarray, origins, directions, *, layers: int = 1,
         workers: int | None = None):
    """The first ``layers`` front surfaces along each ray.

    Parameters
    ----------
    kind : ndarray (P,) int64
    params : ndarray (P, 16)
        Packed primitives (module docstring).
    origins : ndarray (3,) or (N, 3)
        One origin for every ray (a pinhole) or one per ray (lens rays).
    directions : ndarray (N, 3)
        Unnormalised directions.
    layers : int
        Surfaces kept per ray: every primitive is convex, so a ray meets its front
        surface at most once (the entry point, or the exit point from inside), and the
        list is those hits nearest first, ties to the earlier primitive, horizon hits
        (+inf) after every finite one.
    workers : int, optional
        Threads (row blocks); the result is the same for any number.

    Returns
    -------
    obj : ndarray (N, layers) int32
        Primitive index, -1 where the ray has fewer surfaces.
    face : ndarray (N, layers) int8
    dist : ndarray (N, layers)
        Ray parameter (``o + dist * d``); +inf where there is no surface.
    """
    d = np.ascontiguousarray(directions, dtype=np.float64)
    if d.ndim != 2 or d.shape[1] != 3:
        raise ValueError(f"directions must have shape (N, 3), got {d.shape}")
    o = np.ascontiguousarray(origins, dtype=np.float64)
    one = o.ndim == 1
    o = o.reshape(1, 3) if one else o
    if not one and o.shape != d.shape:
        raise ValueError(f"origins must have shape (3,) or {d.shape}, got {o.shape}")
    layers = int(layers)
    if layers < 1:
        raise ValueError(f"layers must be >= 1, got {layers}")
    n = d.shape[0]
    obj = np.empty((n, layers), dtype=np.int32)
    face = np.empty((n, layers), dtype=np.int8)
    dist = np.empty((n, layers))
    kind = np.ascontiguousarray(kind, dtype=np.int64)
    prm = np.ascontiguousarray(params, dtype=np.float64)

    def run(a, b):
        _first_hits_kernel(kind, prm, o, one, d, layers, obj, face, dist, a, b)

    for_row_blocks(run, n, workers=workers)
    return obj, face, dist
