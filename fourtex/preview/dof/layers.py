"""The depth-of-field A-buffer: depth-peeled surfaces per pixel with sub-pixel coverage, culled as the thesis says.

A *fragment* is one surface seen inside one pixel: which primitive (and box face)
it is, its view depth, its coverage of the pixel and its colour. The A-buffer keeps
every fragment of every pixel, nearest first, in one flat table (:class:`ABuffer`).

Building it (:func:`build_abuffer`, docs/dof.md "The A-buffer"):

1. **Depth peeling** at the pixel centre: the first ``layers`` front surfaces of the
   primary ray (:func:`fourtex.preview.geometry.trace_layers`). A ray with fewer
   surfaces escapes to the background, which becomes a fragment at infinite depth.
2. **Sub-pixel coverage**: pixels whose centre list differs from one of their eight
   neighbours' (an edge runs through them) cast a ``samples x samples`` grid of
   sub-pixel rays, each peeled to ``layers`` surfaces as well
   (:func:`fourtex.preview.geometry.cast`). A fragment's *area* is the fraction
   of those rays that meet it; surfaces met only by sub-pixel rays (a thin bar between
   two pixel centres) become fragments too. Elsewhere every centre fragment covers the
   whole pixel.
3. **Coverage** blends the centre ray's verdict (1 or 0) into the area as the blur
   grows: ``coverage = centre + w (area - centre)`` with ``w = min(1, c)``, ``c`` the
   fragment's circle of confusion in pixels. In focus the A-buffer then point-samples
   the pixel exactly as the pinhole render does (so a sharp frame is the pinhole frame
   bit for bit), and a blur of a pixel or more integrates the pixel's area, which is
   what lets a thin out-of-focus occluder keep its true weight.
4. **Culling** (thesis §3.3), front to back per pixel: behind an opaque fragment
   (coverage 1) that is in focus (``c <= 1`` pixel: every lens ray of the pixel meets
   it) or behind the plane of focus, nothing is kept; behind any other opaque
   fragment, fragments at nearly the same depth (lens parallax below
   :data:`CULL_PARALLAX` pixels: hidden from every lens point) are dropped.
5. **Shading**: the surviving fragments are shaded by the render's own stages. Layer 0
   at the pixel centre *is* the pinhole render's pixel; deeper centre layers and
   sub-pixel fragments are shaded at their own ray (texture footprint, bump, lighting).

A fragment's colour is its surface's radiance composited over the background
(``color + (1 - alpha) background``), as the pinhole composite does: texture alpha
shows the background at the surface, not what lies behind it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numba import njit

from fourtex._kernels.threads import for_row_blocks
from fourtex.preview.dof.coc import FOCUS_EPS, Lens
from fourtex.preview.geometry import Camera, PackedScene, cast, hits_at, pack_primitives

__all__ = [
    "ABuffer",
    "build_abuffer",
    "edge_pixels",
    "subpixel_offsets",
    "see_through_mask",
    "BACKGROUND",
    "CULL_FOCUS",
    "CULL_PARALLAX",
    "OPAQUE",
    "MASK_COC",
    "DEFAULT_SAMPLES",
]

#: ``obj`` of the background fragment (a ray that escapes every surface).
BACKGROUND = -1
#: ``source`` of a fragment met only by sub-pixel rays, and of the background.
FROM_SAMPLES, FROM_BACKGROUND = -1, -2
#: An opaque fragment with a circle of confusion up to this many pixels hides everything
#: behind it: the pixel's lens rays cross its depth inside a disk of that diameter,
#: which fits inside the pixel.
CULL_FOCUS = 1.0
#: Behind an opaque fragment, fragments whose depth differs by less than this lens
#: parallax in pixels (``|c_s(z1) - c_s(z2)|``) stay hidden from every lens point.
CULL_PARALLAX = 1.0
#: Coverage at or above ``1 - OPAQUE`` counts as opaque (rounding of sample fractions).
OPAQUE = 1e-12
#: Sub-pixel rays per axis at edge pixels (a 4 x 4 grid: coverage in steps of 1/16).
DEFAULT_SAMPLES = 4
#: The see-through mask takes foregrounds blurred over at least this many pixels.
MASK_COC = 2.0


@dataclass
class ABuffer:
    """Every fragment of every pixel, nearest first.

    Attributes
    ----------
    width, height : int
    offsets : ndarray (H*W + 1,) int64
        Pixel ``p`` owns rows ``offsets[p]:offsets[p+1]`` of the fragment arrays.
    pixel : ndarray (F,) int64
        Flat pixel index ``y * W + x`` of each fragment.
    rank : ndarray (F,) int32
        Position in its pixel's list (0 = nearest): the fragment's layer.
    obj : ndarray (F,) int32
        Primitive index, :data:`BACKGROUND` (-1) for the background.
    face : ndarray (F,) int8
    depth : ndarray (F,)
        View depth, +inf for the background (and the horizon).
    coverage : ndarray (F,)
        Share of the pixel in [0, 1] (see the module docstring).
    source : ndarray (F,) int32
        Centre-ray layer it came from (0, 1, ...), -1 sub-pixel rays only, -2 background.
    color : ndarray (F, C)
        Radiance composited over the background (linear light).
    coc : ndarray (F,)
        Signed circle of confusion ``c_s`` in pixels (negative in front of the focus).
    stats : dict
        Counts: fragments, edge pixels, sub-pixel rays, culled, overflow, per-layer.
    """

    width: int
    height: int
    offsets: np.ndarray
    pixel: np.ndarray
    rank: np.ndarray
    obj: np.ndarray
    face: np.ndarray
    depth: np.ndarray
    coverage: np.ndarray
    source: np.ndarray
    color: np.ndarray
    coc: np.ndarray
    stats: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return self.pixel.shape[0]

    def count(self) -> np.ndarray:
        """Fragments per pixel, (H, W)."""
        return np.diff(self.offsets).reshape(self.height, self.width)

    def layer(self, k: int, name: str, fill=np.nan) -> np.ndarray:
        """Field ``name`` of each pixel's rank-``k`` fragment as an (H, W, ...) array (``fill`` where none)."""
        vals = getattr(self, name)
        out = np.full((self.width * self.height,) + vals.shape[1:], fill,
                      dtype=np.result_type(vals.dtype, np.asarray(fill).dtype))
        m = self.rank == k
        out[self.pixel[m]] = vals[m]
        return out.reshape((self.height, self.width) + vals.shape[1:])


def subpixel_offsets(n: int) -> np.ndarray:
    """An ``n x n`` grid of sub-pixel offsets (cell centres, pixels), nearest the centre first.

    Returns (n*n, 2). The order (by distance from the centre, then row-major) decides
    which sub-pixel ray shades a fragment the centre ray misses: the nearest one.
    """
    n = int(n)
    if n < 1:
        raise ValueError(f"samples per axis must be >= 1, got {n}")
    c = (np.arange(n) + 0.5) / n - 0.5
    oy, ox = np.meshgrid(c, c, indexing="ij")
    off = np.stack([ox.ravel(), oy.ravel()], axis=-1)
    order = np.lexsort((np.arange(n * n), np.round(np.hypot(off[:, 0], off[:, 1]), 12)))
    return off[order]


@njit(cache=True, nogil=True)
def _edge_kernel(obj, face, W, H, out, start, stop):
    K = obj.shape[0]
    for p in range(start, stop):
        y, x = p // W, p % W
        e = False
        for dy in range(-1, 2):
            yy = y + dy
            if yy < 0 or yy >= H or e:
                continue
            for dx in range(-1, 2):
                xx = x + dx
                if xx < 0 or xx >= W or (dx == 0 and dy == 0):
                    continue
                q = yy * W + xx
                for k in range(K):
                    if obj[k, p] != obj[k, q] or face[k, p] != face[k, q]:
                        e = True
                        break
                if e:
                    break
        out[p] = e


def edge_pixels(obj: np.ndarray, face: np.ndarray, width: int, height: int, *,
                workers: int | None = None) -> np.ndarray:
    """Pixels whose centre-ray surface list differs from one of their 8 neighbours'.

    ``obj``, ``face``: (K, H*W) ids of the centre layers (-1 beyond the last surface).
    Returns a flat bool mask (H*W,).
    """
    obj = np.ascontiguousarray(obj, dtype=np.int32)
    face = np.ascontiguousarray(face, dtype=np.int8)
    out = np.zeros(width * height, dtype=bool)

    def run(a, b):
        _edge_kernel(obj, face, width, height, out, a, b)

    for_row_blocks(run, width * height, workers=workers)
    return out


@njit(cache=True, nogil=True)
def _signed_coc(z, aperture, zf, scale):
    if z == np.inf:
        return aperture / zf * scale
    return aperture * (1.0 / zf - 1.0 / z) * scale


class _Layers(NamedTuple):
    """Surfaces met by rays: primitive, face, distance (centre rays (K, N); sub-pixel rays (R, K))."""

    obj: np.ndarray
    face: np.ndarray
    dist: np.ndarray


class _Cull(NamedTuple):
    """Scalars of coverage and culling: the lens (aperture, focus distance, pixel scale) and the thresholds."""

    aperture: float
    zf: float
    scale: float
    cull: bool
    cull_focus: float
    cull_parallax: float
    opaque: float
    focus_eps: float


class _Slots(NamedTuple):
    """Per-pixel fragment slots the merge fills: count (N,) and (N, capacity) tables."""

    n: np.ndarray
    obj: np.ndarray
    face: np.ndarray
    dist: np.ndarray
    cov: np.ndarray
    src: np.ndarray
    rep: np.ndarray


# long: the compiled merge-cover-cull loop of one pass; numba inlines no closures and a split
# would pass a dozen per-pixel locals through each call.
@njit(cache=True, nogil=True)
def _merge_kernel(centre, sub, edge_index, S, rule, slots, counters, start, stop):
    """Merge, cover and cull the fragments of pixels ``[start, stop)`` into ``slots``.

    One per-pixel loop over ten scratch arrays, kept whole (over 80 lines): split into
    steps it would hand them all on (docs/choices.md,
    "Kernel arguments: NamedTuples at the entry, plain arrays in the steps (issue 8)").
    """
    cobj, cface, cdist = centre.obj, centre.face, centre.dist
    sobj, sface, sdist = sub.obj, sub.face, sub.dist
    aperture, zf, scale, cull = rule.aperture, rule.zf, rule.scale, rule.cull
    cull_focus, cull_parallax, opaque, focus_eps = rule.cull_focus, rule.cull_parallax, rule.opaque, rule.focus_eps
    out_n, out_obj, out_face, out_dist = slots.n, slots.obj, slots.face, slots.dist
    out_cov, out_src, out_rep = slots.cov, slots.src, slots.rep
    K = cobj.shape[0]
    M = out_obj.shape[1]
    T = K * (S + 1) + 1
    tobj = np.empty(T, np.int32)
    tface = np.empty(T, np.int8)
    tdist = np.empty(T)
    tcent = np.empty(T, np.int8)
    tcnt = np.empty(T, np.int64)
    tsrc = np.empty(T, np.int32)
    trep = np.empty(T, np.int64)
    tcov = np.empty(T)
    tcs = np.empty(T)
    order = np.empty(T, np.int64)
    for p in range(start, stop):
        n = 0
        nc = 0
        for k in range(K):
            o = cobj[k, p]
            if o < 0:
                break
            tobj[n], tface[n], tdist[n], tcent[n], tcnt[n], tsrc[n], trep[n] = o, cface[k, p], cdist[k, p], 1, 0, k, -1
            n += 1
            nc += 1
        if nc < K:  # the centre ray escapes to the background
            tobj[n], tface[n], tdist[n], tcent[n], tcnt[n], tsrc[n], trep[n] = -1, 0, np.inf, 1, 0, -2, -1
            n += 1
        e = edge_index[p]
        if e >= 0:
            for s in range(S):
                r = e * S + s
                nh = 0
                for k in range(K):
                    o = sobj[r, k]
                    if o < 0:
                        break
                    nh += 1
                    f = sface[r, k]
                    j = 0
                    while j < n and not (tobj[j] == o and tface[j] == f):
                        j += 1
                    if j < n:
                        tcnt[j] += 1
                    else:
                        tobj[n], tface[n], tdist[n] = o, f, sdist[r, k]
                        tcent[n], tcnt[n], tsrc[n], trep[n] = 0, 1, -1, r
                        n += 1
                if nh < K:
                    j = 0
                    while j < n and tobj[j] != -1:
                        j += 1
                    if j < n:
                        tcnt[j] += 1
                    else:
                        tobj[n], tface[n], tdist[n], tcent[n], tcnt[n], tsrc[n], trep[n] = -1, 0, np.inf, 0, 1, -2, r
                        n += 1
        for j in range(n):
            tcs[j] = _signed_coc(tdist[j], aperture, zf, scale)
            centre = float(tcent[j])
            area = tcnt[j] / S if e >= 0 else centre
            c = abs(tcs[j])
            w = 0.0 if c < focus_eps else min(1.0, c)
            tcov[j] = centre + w * (area - centre)
        # Nearest first (stable insertion sort: ties keep the centre layers' order).
        for j in range(n):
            order[j] = j
        for j in range(1, n):
            v = order[j]
            m = j
            while m > 0 and tdist[order[m - 1]] > tdist[v]:
                order[m] = order[m - 1]
                m -= 1
            order[m] = v
        kept = 0
        cut = False
        has_front = False
        front_cs = 0.0
        for jj in range(n):
            j = order[jj]
            if not tcov[j] > 0.0:
                continue
            if cull and cut:
                counters[0] += 1
                continue
            if cull and has_front and abs(tcs[j] - front_cs) < cull_parallax:
                counters[1] += 1
                continue
            if kept >= M:
                counters[2] += 1
                continue
            out_obj[p, kept], out_face[p, kept], out_dist[p, kept] = tobj[j], tface[j], tdist[j]
            out_cov[p, kept], out_src[p, kept], out_rep[p, kept] = tcov[j], tsrc[j], trep[j]
            kept += 1
            if tcov[j] >= 1.0 - opaque:
                if abs(tcs[j]) <= cull_focus or tdist[j] >= zf:
                    cut = True
                else:
                    has_front = True
                    front_cs = tcs[j]
        out_n[p] = kept


def _merge(centre: _Layers, sub: _Layers, edge_index: np.ndarray, S: int, lens: Lens, cull: bool, capacity: int,
           workers: int | None) -> tuple[_Slots, np.ndarray]:
    """Run :func:`_merge_kernel` over every pixel; returns the slots and the culling counters (3,)."""
    n = centre.obj.shape[1]
    # The kernel writes every pixel's first n slots; only those are ever read.
    slots = _Slots(np.empty(n, np.int64), np.empty((n, capacity), np.int32), np.empty((n, capacity), np.int8),
                   np.empty((n, capacity)), np.empty((n, capacity)), np.empty((n, capacity), np.int32),
                   np.empty((n, capacity), np.int64))
    rule = _Cull(float(lens.aperture), float(lens.focus_distance), float(lens.scale), bool(cull), CULL_FOCUS,
                 CULL_PARALLAX, OPAQUE, FOCUS_EPS)
    blocks = []

    def run(a, b):
        # Per-block counters, summed afterwards: no shared writes between threads.
        c = np.zeros(3, np.int64)
        _merge_kernel(centre, sub, edge_index, S, rule, slots, c, a, b)
        blocks.append(c)

    for_row_blocks(run, n, workers=workers)
    counters = np.sum(blocks, axis=0) if blocks else np.zeros(3, np.int64)
    return slots, counters


class _Fragments(NamedTuple):
    """The kept fragments, pixel-major: pixel, primitive, face, view depth, coverage, source, sub-pixel ray."""

    pix: np.ndarray
    obj: np.ndarray
    face: np.ndarray
    depth: np.ndarray
    cov: np.ndarray
    src: np.ndarray
    rep: np.ndarray


class _Screen(NamedTuple):
    """Screen points of the pixel centres (N,) and of the sub-pixel rays (E*S,)."""

    X: np.ndarray
    Y: np.ndarray
    sx: np.ndarray
    sy: np.ndarray


def _subpixel_rays(camera: Camera, X: np.ndarray, Y: np.ndarray, edges: np.ndarray, offs: np.ndarray, K: int,
                   prims, packed: PackedScene | None, workers: int | None) -> tuple[_Screen, _Layers]:
    """The screen points of the edge pixels' sub-pixel rays and their first ``K`` surfaces."""
    if not edges.size:
        return (_Screen(X, Y, np.zeros(0), np.zeros(0)),
                _Layers(np.full((0, K), -1, np.int32), np.zeros((0, K), np.int8), np.full((0, K), np.inf)))
    packed = packed if packed is not None else pack_primitives(prims)
    sx = (X[edges][:, None] + offs[None, :, 0]).ravel()
    sy = (Y[edges][:, None] + offs[None, :, 1]).ravel()
    return _Screen(X, Y, sx, sy), _Layers(*cast(packed, camera.position, camera.directions(sx, sy), layers=K,
                                                 workers=workers))


def _compact(slots: _Slots, N: int) -> tuple[_Fragments, np.ndarray, np.ndarray]:
    """The per-pixel slots as one pixel-major table; returns it, the pixel offsets (N+1,) and each fragment's rank."""
    capacity = slots.obj.shape[1]
    n = slots.n
    slot = np.arange(capacity)[None, :] < n[:, None]
    pix = np.repeat(np.arange(N, dtype=np.int64), n)
    offsets = np.zeros(N + 1, np.int64)
    np.cumsum(n, out=offsets[1:])
    rank = (np.arange(pix.shape[0], dtype=np.int64) - offsets[:-1][pix]).astype(np.int32)
    frags = _Fragments(pix, slots.obj[slot], slots.face[slot], slots.dist[slot], slots.cov[slot], slots.src[slot],
                       slots.rep[slot])
    return frags, offsets, rank


def _colors(camera: Camera, prims, frags: _Fragments, base_image: np.ndarray, background, shade,
            screen: _Screen) -> tuple[np.ndarray, int]:
    """Every fragment's colour (F, C) and how many were shaded at their own ray."""
    N = camera.width * camera.height
    C = base_image.shape[1]
    pix, src = frags.pix, frags.src
    color = np.empty((pix.shape[0], C))
    # Layer 0 at the centre is the pinhole pixel; the background is the escaped ray's colour.
    m0 = src == 0
    color[m0] = base_image[pix[m0]]
    mb = src == FROM_BACKGROUND
    color[mb] = np.broadcast_to(np.asarray(background, dtype=np.float64), (N, C))[pix[mb]]
    # Deeper centre layers and sub-pixel fragments: exact hits of their own ray, shaded.
    m = np.flatnonzero((src >= 1) | (src == FROM_SAMPLES))
    if m.size:
        X, Y, sx, sy = screen
        centre_ray = src[m] >= 1
        r = np.where(centre_ray, 0, frags.rep[m])
        hx = np.where(centre_ray, X[pix[m]], sx[r] if sx.size else 0.0)
        hy = np.where(centre_ray, Y[pix[m]], sy[r] if sy.size else 0.0)
        hits = hits_at(prims, camera.position, camera.directions(hx, hy), frags.obj[m], frags.face[m],
                       frags.depth[m], camera.d_dX, camera.d_dY)
        color[m] = shade(hits, hx, hy)
    return color, int(m.size)


# long: keyword-only knobs with documented defaults (docs/dof.md) after the five things it builds from.
def build_abuffer(camera: Camera, prims, lens: Lens, centre: list, base_image: np.ndarray, background: np.ndarray,
                  shade, *, samples: int = DEFAULT_SAMPLES, cull: bool = True, packed: PackedScene | None = None,
                  workers: int | None = None) -> ABuffer:
    """Build the A-buffer of one frame (see the module docstring).

    Seven inputs that make the frame and four keyword options with defaults (11
    parameters): grouping them would only rename them for the callers.

    Parameters
    ----------
    camera : Camera
    prims : sequence of primitives
    lens : Lens
    centre : list of Hits
        The centre rays' layers (:func:`fourtex.preview.geometry.trace_layers`; only
        ``obj``, ``face`` and ``dist`` are read); their count is the number of layers
        peeled per ray.
    base_image : ndarray (H*W, C)
        The pinhole render (the colour of every layer-0 centre fragment).
    background : ndarray (C,) or (H*W, C)
        The colour of a ray that escapes every surface (per pixel: what the render's
        shading stages give a miss there), the colour of background fragments.
    shade : callable
        ``shade(hits, X, Y) -> (M, C)``: composited colour of arbitrary hits (the
        render's shading stages, :func:`fourtex.preview.pipeline.shade_hits`).
    samples : int
        Sub-pixel rays per axis at edge pixels.
    cull : bool
        Apply the thesis's culling (the default; False keeps every fragment, to measure it).
    packed : PackedScene, optional
        ``prims`` packed for the ray caster (built if not given).
    workers : int, optional
        Threads; the result is the same for any number.
    """
    W, H = camera.width, camera.height
    N = W * H
    K = len(centre)
    rays = _Layers(*(np.ascontiguousarray(np.stack([getattr(h, f) for h in centre])) for f in ("obj", "face", "dist")))
    edges = np.flatnonzero(edge_pixels(rays.obj, rays.face, W, H, workers=workers))
    offs = subpixel_offsets(samples)
    S = offs.shape[0]
    X, Y = camera.pixel_centers()
    screen, sub = _subpixel_rays(camera, X, Y, edges, offs, K, prims, packed, workers)
    edge_index = np.full(N, -1, np.int64)
    edge_index[edges] = np.arange(edges.size)
    slots, counters = _merge(rays, sub, edge_index, S, lens, bool(cull), K + 3, workers)
    frags, offsets, rank = _compact(slots, N)
    color, shaded = _colors(camera, prims, frags, base_image, background, shade, screen)
    stats = {"fragments": int(frags.pix.shape[0]), "edge_pixels": int(edges.size),
             "subpixel_rays": int(edges.size * S), "culled_behind_opaque": int(counters[0]),
             "culled_same_depth": int(counters[1]), "overflow": int(counters[2]), "shaded": shaded,
             "per_layer": [int(x) for x in np.bincount(rank, minlength=1)]}
    return ABuffer(W, H, offsets, frags.pix, rank, frags.obj.astype(np.int32), frags.face.astype(np.int8),
                   frags.depth, frags.cov, frags.src.astype(np.int32), color, lens.signed_coc(frags.depth), stats)


@njit(cache=True, nogil=True)
def _mask_kernel(cand, W, H, radius, z0cs, near_cs, out):
    for i in range(cand.shape[0]):
        p = cand[i]
        y, x = p // W, p % W
        r = radius[i]
        ri = int(np.floor(r))
        found = False
        for dy in range(-ri, ri + 1):
            yy = y + dy
            if yy < 0 or yy >= H:
                continue
            for dx in range(-ri, ri + 1):
                if dx * dx + dy * dy > r * r:
                    continue
                xx = x + dx
                if xx < 0 or xx >= W:
                    continue
                if near_cs[yy * W + xx] - z0cs[i] >= 1.0:
                    found = True
                    break
            if found:
                break
        out[p] = found


def see_through_mask(ab: ABuffer, *, min_coc: float = MASK_COC) -> np.ndarray:
    """Pixels where an out-of-focus foreground partly covers what lies behind it, (H, W) bool.

    Pixel ``p`` is in the mask when its nearest fragment lies in front of the plane of
    focus with a circle of confusion of at least ``min_coc`` pixels, another fragment
    lies behind it (at a lens parallax of at least 1 pixel), and within half that
    circle of confusion of ``p`` there is a pixel whose nearest fragment is farther by
    at least 1 pixel of parallax. Then ``p``'s lens rays cross the foreground's depth
    on a disk that reaches past the foreground's silhouette: the thin-lens image mixes
    the foreground with the surface it hides, which a single layer does not have.
    """
    N = ab.width * ab.height
    first = ab.offsets[:-1]
    has = np.diff(ab.offsets) > 0
    near_cs = np.full(N, np.inf)
    near_cs[has] = ab.coc[first[has]]
    second = has & (np.diff(ab.offsets) > 1)
    cand = np.zeros(N, dtype=bool)
    idx = np.flatnonzero(second)
    cs0 = ab.coc[first[idx]]
    cs1 = ab.coc[first[idx] + 1]
    ok = (cs0 <= -min_coc) & (cs1 - cs0 >= 1.0)
    cand[idx[ok]] = True
    c_idx = np.flatnonzero(cand)
    out = np.zeros(N, dtype=bool)
    if c_idx.size:
        _mask_kernel(c_idx, ab.width, ab.height, 0.5 * np.abs(near_cs[c_idx]), near_cs[c_idx], near_cs, out)
    return out.reshape(ab.height, ab.width)
