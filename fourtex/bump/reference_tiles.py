"""The tiled kernel of the converged bump reference: adaptive midpoint rules on kd nodes of each wide footprint.

:mod:`fourtex.bump.reference` has the method and its measurements; this module is its
compiled part. A pixel's window (the Gaussian pixel filter over ``|J^-1 d| <= 3 sigma``,
in level-0 texels) is cut into root tiles of TILE_STEPS x TILE_STEPS points of the first
lattice (spacing ``h``). A **node** is a rectangle ``[x0, x0 + 4 dx] x [y0, y0 + 4 dy]``
with an **axis** (0: x, 1: y; the direction its bilinear normals turn more). Its
**level** ``L`` is the midpoint rule of ``4 * 2^L`` cells along the axis by 4 across,
each sample a sharply shaded bilinear normal weighted by the Gaussian; levels 0, 1, 2 give
the node two successive pairs, its signed changes ``dprev`` (level 1 - level 0) and
``dlast`` (2 - 1), and its estimate (level 2).

A split halves a node along its axis (a binary kd split). A child's level 0 is its
parent's level 1 restricted to the child's half (a 4 x 4 midpoint rule of the child),
and when the child keeps the parent's axis its level 1 is the parent's level 2
restricted: so a child shades only its level 2 (64 points), not three levels. Levels
record their sums per half (level 1) and per quarter (level 2) along the axis for that.

A root is **tame** when the environment its samples can read (the max and min mips
over its normal cones, :mod:`fourtex.bump.envbound`) varies by at most TAME: no
highlight can hide in it, its levels 0 and 1 estimate it, and its level 2 is shaded only
if a round selects it (then it is split in a later round, like any node).

One level of one node is one call of :func:`_shade_level`, in passes over its points
(at most MAX_POINTS): their coordinates and Gaussian exponents (the window cut once per
row), the weights (vectorised exp), the world normals and their mirror images of the
view vector, the lat-long angles (vectorised atan2, :mod:`fourtex._kernels.latlong`),
and the environment readings summed per piece. The kernel's arrays travel loose or in
`_Tables` (once per node), never in tuples handed to the per-level steps: numba
reference-counts every array of a tuple at every call (docs/choices.md, "Kernel arguments:
NamedTuples at the entry, plain arrays in the steps (issue 8)"), which cost 0.6 us per
level here, as much as 20 samples.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from fourtex._kernels.fastmath import exp_neg
from fourtex._kernels.latlong import latlong_angles
from fourtex.bump.envbound import MaxMip, node_bounds, pack_mip
from fourtex.bump.envmap import CUT
from fourtex.bump.shading import WINDOW, _bilinear_normal, _pixel

__all__ = ["TILE_STEPS", "BASE_LEVELS", "SELECT", "SEEN", "TAME", "OUTLIER", "MAX_POINTS", "TileOptions",
           "TileOutputs", "TilePixels", "tiled_kernel", "new_outputs", "kernel_tables"]

#: Points per side of a node's level 0 (a root tile is 2 x 2 texels at the default spacing
#: 0.5).
TILE_STEPS = 4
#: Levels of every node (two pairs of successive estimates).
BASE_LEVELS = 3
#: Each round splits the leaves whose excess over their share of the tolerance is at
#: least SELECT times the worst leaf's (the sun's streak first, quadrature noise last).
SELECT = 0.25
#: A node has seen the brightest environment its cones can read once a sample reached
#: SEEN times it (a bilinear texel's peak is only met at its centre); until then the
#: shortfall counts as a possible hidden highlight. Measured on 300 full-frame reeded
#: pixels against the exact reference: 0 leaves 2 pixels off by > 2 tol while reported
#: converged; 0.03 none (0.0014 RMS, 8 % slower); 0.1 0.0004 RMS but 1.5x slower.
SEEN = 0.03
#: A root is **tame** when the environment its samples can read varies by at most this
#: factor (its max-mip bound over its min-mip bound): no highlight can hide in it, so one
#: pair of levels (0, 1) estimates it, and level 2 is shaded only if it is split.
TAME = 4.0
#: Leaves whose weighted change passes OUTLIER times their share count with |change| in
#: the pixel's error estimate; the rest sum with their signs (quadrature noise cancels).
OUTLIER = 4.0

#: Channels the kernel works in: the environment and the light colour are padded with
#: zeros to 4 (a texel is one 4-lane load; every channel loop has a fixed length).
LANES = 4
# A record of samples (`_shade_cells`): the weighted radiance sums of the LANES channels,
# the weight sum, the points, the brightest sample (max channel).
_SW, _SN, _SMAX = LANES, LANES + 1, LANES + 2
REC = LANES + 3

# Columns of a node's row in the node table ``nd``: its geometry and state, then its
# estimate's sums S and its last two changes DP, DL (LANES each).
X0, Y0, DX, DY, DEPTH, LEAF, AXIS, WEIGHT, VMAX, GAP, TOP, LEVELS, CW, KIND, EXC = range(15)
S0 = 15
DP0 = S0 + LANES
DL0 = DP0 + LANES
NODE_FIELDS = DL0 + LANES
# Records of a node in ``recs (rows, RECORDS, REC)``: level 0, level 1's halves and
# level 2's quarters along its axis (a child takes its levels 0 and 1 from these).
R0, R1, R2 = 0, 1, 3
RECORDS = 7


class TileOptions(NamedTuple):
    """How the tiled kernel refines (scalars).

    Attributes
    ----------
    sigma : float
        Pixel-filter standard deviation, pixels.
    spacing : float
        First-lattice spacing ``h``, level-0 texels.
    tolerance : float
        Wanted error estimate per pixel, linear radiance.
    max_depth : int
        Most binary splits of a root (finest spacing along the axis ``h / 4 / 2^max_depth``).
    max_samples : int
        Sample cap per pixel.
    gap_test : bool
        Count possible hidden highlights (environment shading only).
    tame : float
        TAME, the environment range under which a root is tame (0: no root is).
    """

    sigma: float
    spacing: float
    tolerance: float
    max_depth: int
    max_samples: int
    gap_test: bool
    tame: float


class TileOutputs(NamedTuple):
    """Per-pixel outputs of :func:`tiled_kernel`, rows ``0..N-1``.

    Attributes
    ----------
    radiance : ndarray (N, C)
    error : ndarray (N,)
        The error estimate.
    depth : ndarray (N,) int64
        Deepest binary split.
    samples : ndarray (N,) int64
        Shading samples (0: no lattice point in the window; the caller shades it per pixel).
    capped : ndarray (N,) int64
        1 where the sample cap stopped the refinement.
    """

    radiance: np.ndarray
    error: np.ndarray
    depth: np.ndarray
    samples: np.ndarray
    capped: np.ndarray


class _Window(NamedTuple):
    """A pixel's Gaussian window in level-0 texel coordinates: centre ``(u0, w0)``, the form
    ``M = J^-T J^-1`` (``m00, m01, m11``), radius ``R`` (``|J^-1 d| <= R``) and ``inv = 1 / (2 sigma^2)``."""

    u0: float
    w0: float
    m00: float
    m01: float
    m11: float
    R: float
    inv: float


class _Look(NamedTuple):
    """How one pixel reads the shading of a sharp normal (scalars, set once per pixel).

    Envmap (``mode`` 0): the environment levels ``a`` and ``b`` around the pixel ray's own
    blur (first row ``off``, size ``w x h``, blend weight ``s``; ``sb = 0``: one level),
    as :func:`fourtex.bump.envmap.env_lookup` picks them for the variance ``ray_var``.
    Phong (``mode`` 1): the unit half vector ``(hx, hy, hz)`` (``lit`` 0 when the light
    and the camera are opposite: nothing is reflected) and the exponent.
    """

    mode: int
    off_a: int
    wa: int
    ha: int
    sa: float
    off_b: int
    wb: int
    hb: int
    sb: float
    hx: float
    hy: float
    hz: float
    lit: int
    exponent: float


class _Cells(NamedTuple):
    """A midpoint rule: ``mx x my`` cells of ``dx x dy`` from ``(x0, y0)``, its sums kept in
    ``parts`` equal pieces along ``axis``."""

    x0: float
    y0: float
    dx: float
    dy: float
    mx: int
    my: int
    axis: int
    parts: int


@njit(cache=True)
def look_of(sh, px):
    """The `_Look` of pixel ``px`` under the shader ``sh`` (:class:`fourtex.bump.shading._Shader`)."""
    if sh.mode == 0:
        kappa = 1.0 / px.ray_var if px.ray_var > 0.0 else 1e300
        nlev = sh.env_levels
        if kappa >= sh.env_kappa0:
            x = 0.0
        else:
            x = 0.5 * math.log2(sh.env_kappa0 / kappa)
        x = min(max(x, 0.0), nlev - 1.0)
        j = int(math.floor(x))
        f = x - j
        if j >= nlev - 1:
            j = nlev - 1
            f = 0.0
        jb = min(j + 1, nlev - 1)
        return _Look(0, sh.env_offsets[j], sh.env_widths[j], sh.env_heights[j], 1.0 - f,
                     sh.env_offsets[jb], sh.env_widths[jb], sh.env_heights[jb], f, 0.0, 0.0, 1.0, 0, 0.0)
    vx, vy, vz = px.to_camera
    hx = sh.light_dir[0] + vx
    hy = sh.light_dir[1] + vy
    hz = sh.light_dir[2] + vz
    hl = math.sqrt(hx * hx + hy * hy + hz * hz)
    lit = 1 if hl > 0.0 else 0
    if hl == 0.0:
        hl = 1.0
    return _Look(1, 0, 1, 1, 0.0, 0, 1, 1, 0.0, hx / hl, hy / hl, hz / hl, lit, sh.light_exponent)


#: Most points of one level of a node (level 2: 16 x 4): the size of the sample buffers.
MAX_POINTS = 16 * TILE_STEPS
# Rows of the work array ``work (WORK_ROWS, MAX_POINTS)``. Per point: its Gaussian
# weight, piece, cell indices along x and y, and the shading it takes (_IDX). Per
# shading: texel coordinates, world normal or reflected direction, lat-long angles, and
# (shared shadings) radiance.
_G, _PART, _I, _J, _IDX, _U, _V, _X, _Y, _Z, _PHI, _THETA, _L0 = range(13)
WORK_ROWS = _L0 + LANES
# What a node's bilinear normals depend on (KIND), from its texels: both coordinates,
# u only (its texels are equal down every column), v only (along every row), neither.
_BOTH, _U_ONLY, _V_ONLY, _CONSTANT = 0, 1, 2, 3


class TilePixels(NamedTuple):
    """The pixels the tiled kernel shades.

    Attributes
    ----------
    s, t : ndarray (N,) float64
        Normalised normal-map coordinates (wrapped).
    J : ndarray (N, 2, 2) float64
        Footprints, level-0 normal-map texels per pixel.
    """

    s: np.ndarray
    t: np.ndarray
    J: np.ndarray


class _Tables(NamedTuple):
    """The kernel's read-only arrays (:func:`kernel_tables`).

    Attributes
    ----------
    normals : ndarray (H, W, 3) float64
        Level-0 unit normals, tangent space.
    table : ndarray (P, LANES) float64
        Envmap: the environment's levels (as ``EnvMap.data``), channels zero-padded to
        LANES; Phong: one row, the light's colour.
    mip_values, mip_sizes : ndarray (2, Q) float64, (3, levels) int64
        The environment's max and min mips (:func:`fourtex.bump.envbound.pack_mip`).
    """

    normals: np.ndarray
    table: np.ndarray
    mip_values: np.ndarray
    mip_sizes: np.ndarray


class _Pix(NamedTuple):
    """One pixel's scalars: its frame (`fourtex.bump.shading._Pixel`), how it shades
    (`_Look`), its window (`_Window`) and the lookup's blur ``pad`` (radians)."""

    px: tuple
    look: tuple
    win: tuple
    pad: float


@njit(cache=True, error_model="numpy")
def _points(win, cells, work):
    """The points of the midpoint rule ``cells`` inside the window ``win`` into ``work``
    (rows _U, _V, _G, _PART, _I, _J); returns their count. The window is cut once per row; the
    weights are one vectorised exp over all points."""
    u0, w0, m00, m01, m11, R, inv = win
    x0, y0, dx, dy, mx, my, axis, parts = cells
    n = 0
    for j in range(my):
        v = y0 + (j + 0.5) * dy
        dv = v - w0
        disc = (m01 * m01 - m00 * m11) * dv * dv + m00 * R * R
        if disc < 0.0:
            continue
        sq = math.sqrt(disc)
        lo = max(0, int(math.ceil((u0 + (-m01 * dv - sq) / m00 - x0) / dx - 0.5)))
        hi = min(mx - 1, int(math.floor((u0 + (-m01 * dv + sq) / m00 - x0) / dx - 0.5)))
        row_part = (j * parts) // my
        for i in range(lo, hi + 1):
            u = x0 + (i + 0.5) * dx
            du = u - u0
            work[_U, n] = u
            work[_V, n] = v
            work[_G, n] = -(m00 * du * du + 2.0 * m01 * du * dv + m11 * dv * dv) * inv
            work[_PART, n] = row_part if axis == 1 else (i * parts) // mx
            work[_I, n] = i
            work[_J, n] = j
            n += 1
    for p in range(n):
        work[_G, p] = exp_neg(work[_G, p])
    return n


@njit(cache=True, inline="always")
def _wrap(i, n):
    """``i mod n`` for any int: a select when ``-n <= i < 2n`` (every lattice point of a
    footprint narrower than the map), an integer division only beyond."""
    if i < 0:
        i += n
    elif i >= n:
        i -= n
    if i < 0 or i >= n:
        i %= n
    return i


@njit(cache=True, error_model="numpy")
def _directions(normals, px, mirror, work, n):
    """Per point the renormalised bilinear normal in world space (renormalised once: the
    frame is linear), or with ``mirror`` its mirror image of the view vector, into rows
    _X, _Y, _Z of ``work``."""
    H = normals.shape[0]
    Wn = normals.shape[1]
    T0, T1, T2 = px.tangent
    B0, B1, B2 = px.bitangent
    N0, N1, N2 = px.normal
    vx, vy, vz = px.to_camera
    for p in range(n):
        u = work[_U, p]
        v = work[_V, p]
        xf = math.floor(u)
        yf = math.floor(v)
        fx = u - xf
        fy = v - yf
        ix0 = _wrap(int(xf), Wn)
        iy0 = _wrap(int(yf), H)
        ix1 = ix0 + 1 if ix0 + 1 < Wn else 0
        iy1 = iy0 + 1 if iy0 + 1 < H else 0
        w00 = (1.0 - fx) * (1.0 - fy)
        w10 = fx * (1.0 - fy)
        w01 = (1.0 - fx) * fy
        w11 = fx * fy
        tx = w00 * normals[iy0, ix0, 0] + w10 * normals[iy0, ix1, 0] + w01 * normals[iy1, ix0, 0] \
            + w11 * normals[iy1, ix1, 0]
        ty = w00 * normals[iy0, ix0, 1] + w10 * normals[iy0, ix1, 1] + w01 * normals[iy1, ix0, 1] \
            + w11 * normals[iy1, ix1, 1]
        tz = w00 * normals[iy0, ix0, 2] + w10 * normals[iy0, ix1, 2] + w01 * normals[iy1, ix0, 2] \
            + w11 * normals[iy1, ix1, 2]
        nx = tx * T0 + ty * B0 + tz * N0
        ny = tx * T1 + ty * B1 + tz * N1
        nz = tx * T2 + ty * B2 + tz * N2
        ln = math.sqrt(nx * nx + ny * ny + nz * nz)
        if ln == 0.0:   # no direction: the geometric normal, as a lobe of no direction
            nx, ny, nz = N0, N1, N2
            ln = math.sqrt(nx * nx + ny * ny + nz * nz)
        nx /= ln
        ny /= ln
        nz /= ln
        if mirror:
            nv = nx * vx + ny * vy + nz * vz
            nx, ny, nz = 2.0 * nv * nx - vx, 2.0 * nv * ny - vy, 2.0 * nv * nz - vz
        work[_X, p] = nx
        work[_Y, p] = ny
        work[_Z, p] = nz


@njit(cache=True, error_model="numpy")
def _angles(work, n):
    """The reflected directions' lat-long angles into rows _PHI, _THETA (a loop without
    libm calls: it vectorises)."""
    for p in range(n):
        work[_PHI, p], work[_THETA, p] = latlong_angles(work[_X, p], work[_Y, p], work[_Z, p])


@njit(cache=True, inline="always")
def _bilerp4(table, off, w, h, phi, theta):
    """The bilinear reading (LANES channels) at ``(phi, theta)`` of the lat-long level of
    ``w x h`` texels from row ``off`` of ``table``, longitude wrapping and latitude
    clamped, as :func:`fourtex.bump.envmap.env_lookup` reads it."""
    x = (phi / (2.0 * math.pi) + 0.5) * w - 0.5
    y = theta / math.pi * h - 0.5
    x0 = math.floor(x)
    y0 = math.floor(y)
    fx = x - x0
    fy = y - y0
    # phi in [-pi, pi]: x0 in [-1, w - 1], so the longitude wraps by a select.
    ix0 = _wrap(int(x0), w)
    ix1 = ix0 + 1 if ix0 + 1 < w else 0
    iy0 = min(max(int(y0), 0), h - 1)
    iy1 = min(max(int(y0) + 1, 0), h - 1)
    a00 = off + iy0 * w + ix0
    a10 = off + iy0 * w + ix1
    a01 = off + iy1 * w + ix0
    a11 = off + iy1 * w + ix1
    w00 = (1.0 - fx) * (1.0 - fy)
    w10 = fx * (1.0 - fy)
    w01 = (1.0 - fx) * fy
    w11 = fx * fy
    return (w00 * table[a00, 0] + w10 * table[a10, 0] + w01 * table[a01, 0] + w11 * table[a11, 0],
            w00 * table[a00, 1] + w10 * table[a10, 1] + w01 * table[a01, 1] + w11 * table[a11, 1],
            w00 * table[a00, 2] + w10 * table[a10, 2] + w01 * table[a01, 2] + w11 * table[a11, 2],
            w00 * table[a00, 3] + w10 * table[a10, 3] + w01 * table[a01, 3] + w11 * table[a11, 3])


@njit(cache=True, inline="always")
def _flush(recs, k, row, acc):
    """Add the running sums ``acc`` (LANES sums, weight, points, brightest) to record
    ``recs[k, row]``."""
    for c in range(_SMAX):
        recs[k, row, c] += acc[c]
    recs[k, row, _SMAX] = max(recs[k, row, _SMAX], acc[_SMAX])


@njit(cache=True)
def _read_env(table, look, work, n, recs, k, first):
    """Each point's environment reading (the pixel's one or two levels), weighted, into
    its piece's record ``recs[k, first + piece]`` (summed in registers while the piece
    stays the same)."""
    s0 = s1 = s2 = s3 = wsum = cnt = top = 0.0
    q = int(work[_PART, 0]) if n > 0 else 0
    for p in range(n):
        if int(work[_PART, p]) != q:
            _flush(recs, k, first + q, (s0, s1, s2, s3, wsum, cnt, top))
            s0 = s1 = s2 = s3 = wsum = cnt = top = 0.0
            q = int(work[_PART, p])
        phi, theta = work[_PHI, p], work[_THETA, p]
        r0, r1, r2, r3 = _bilerp4(table, look.off_a, look.wa, look.ha, phi, theta)
        r0, r1, r2, r3 = look.sa * r0, look.sa * r1, look.sa * r2, look.sa * r3
        if look.sb > 0.0:
            b0, b1, b2, b3 = _bilerp4(table, look.off_b, look.wb, look.hb, phi, theta)
            r0, r1, r2, r3 = r0 + look.sb * b0, r1 + look.sb * b1, r2 + look.sb * b2, r3 + look.sb * b3
        g = work[_G, p]
        s0 += g * r0
        s1 += g * r1
        s2 += g * r2
        s3 += g * r3
        wsum += g
        cnt += 1.0
        top = max(top, r0, r1, r2, r3)
    if n > 0:
        _flush(recs, k, first + q, (s0, s1, s2, s3, wsum, cnt, top))


@njit(cache=True)
def _read_phong(table, look, work, n, recs, k, first):
    """Each point's Blinn-Phong radiance of its sharp normal (Toksvig's factor is 1; the
    light's colour is ``table[0]``), weighted, into its piece's record."""
    c0, c1, c2, c3 = table[0, 0], table[0, 1], table[0, 2], table[0, 3]
    cmax = max(c0, c1, c2, c3)
    for p in range(n):
        val = 0.0
        if look.lit:
            val = max(work[_X, p] * look.hx + work[_Y, p] * look.hy + work[_Z, p] * look.hz, 0.0) ** look.exponent
        g = work[_G, p]
        _flush(recs, k, first + int(work[_PART, p]), (g * val * c0, g * val * c1, g * val * c2, g * val * c3, g, 1.0,
                                                      val * cmax))


@njit(cache=True)
def _share(cells, kind, work, n):
    """For a node whose normals depend on u only, v only or neither (``kind``): one shading
    per distinct column, row or none of its points, at their coordinates in rows _U, _V
    (any row's v, column's u: the normal is the same), each point's in _IDX. Returns the
    shadings' count."""
    if kind == _CONSTANT:
        for p in range(n):
            work[_IDX, p] = 0.0
        return 1 if n > 0 else 0
    along = _I if kind == _U_ONLY else _J
    first = 1 << 30
    last = -1
    for p in range(n):
        first = min(first, int(work[along, p]))
        last = max(last, int(work[along, p]))
    for p in range(n):
        work[_IDX, p] = work[along, p] - first
    u, v = work[_U, 0], work[_V, 0]
    for e in range(last - first + 1):
        work[_U, e] = cells.x0 + (first + e + 0.5) * cells.dx if kind == _U_ONLY else u
        work[_V, e] = cells.y0 + (first + e + 0.5) * cells.dy if kind == _V_ONLY else v
    return last - first + 1


@njit(cache=True)
def _radiances(table, look, work, m):
    """The radiance (LANES channels) of shadings ``0..m-1`` into rows _L0.. of ``work``."""
    for e in range(m):
        if look.mode == 0:
            phi, theta = work[_PHI, e], work[_THETA, e]
            r0, r1, r2, r3 = _bilerp4(table, look.off_a, look.wa, look.ha, phi, theta)
            r0, r1, r2, r3 = look.sa * r0, look.sa * r1, look.sa * r2, look.sa * r3
            if look.sb > 0.0:
                b0, b1, b2, b3 = _bilerp4(table, look.off_b, look.wb, look.hb, phi, theta)
                r0, r1, r2, r3 = r0 + look.sb * b0, r1 + look.sb * b1, r2 + look.sb * b2, r3 + look.sb * b3
        else:
            val = 0.0
            if look.lit:
                val = max(work[_X, e] * look.hx + work[_Y, e] * look.hy + work[_Z, e] * look.hz, 0.0) ** look.exponent
            r0, r1, r2, r3 = val * table[0, 0], val * table[0, 1], val * table[0, 2], val * table[0, 3]
        work[_L0, e] = r0
        work[_L0 + 1, e] = r1
        work[_L0 + 2, e] = r2
        work[_L0 + 3, e] = r3


@njit(cache=True)
def _accumulate(work, n, recs, k, first):
    """Each point's shared radiance (row _IDX into rows _L0..), weighted, into its piece's record."""
    for p in range(n):
        e = int(work[_IDX, p])
        g = work[_G, p]
        r0, r1, r2, r3 = work[_L0, e], work[_L0 + 1, e], work[_L0 + 2, e], work[_L0 + 3, e]
        _flush(recs, k, first + int(work[_PART, p]), (g * r0, g * r1, g * r2, g * r3, g, 1.0, max(r0, r1, r2, r3)))


@njit(cache=True)
def _field_kind(normals, x0, y0, sx, sy):
    """What the bilinear normals of ``[x0, x0 + sx] x [y0, y0 + sy]`` depend on (_BOTH,
    _U_ONLY, _V_ONLY, _CONSTANT), from the texels they interpolate: equal down every
    column, the field does not change with v (to rounding), and so on."""
    H = normals.shape[0]
    Wn = normals.shape[1]
    c0 = int(math.floor(x0))
    c1 = int(math.floor(x0 + sx)) + 1
    r0 = int(math.floor(y0))
    r1 = int(math.floor(y0 + sy)) + 1
    same_col = True    # every column one normal: no change along v
    same_row = True    # every row one normal: no change along u
    ya = _wrap(r0, H)
    xa = _wrap(c0, Wn)
    for r in range(r0, r1 + 1):
        y = _wrap(r, H)
        for c in range(c0, c1 + 1):
            x = _wrap(c, Wn)
            for d in range(3):
                if normals[y, x, d] != normals[ya, x, d]:
                    same_col = False
                if normals[y, x, d] != normals[y, xa, d]:
                    same_row = False
        if not same_col and not same_row:
            return _BOTH
    if same_col and same_row:
        return _CONSTANT
    return _U_ONLY if same_col else _V_ONLY


@njit(cache=True)
def _level_cells(nd, k, level, parts):
    """The midpoint rule of node ``k``'s level ``level`` (``4 * 2^level`` cells along its axis)."""
    f = 1 << level
    if nd[k, AXIS] == 0.0:
        return _Cells(nd[k, X0], nd[k, Y0], nd[k, DX] / f, nd[k, DY], TILE_STEPS * f, TILE_STEPS, 0, parts)
    return _Cells(nd[k, X0], nd[k, Y0], nd[k, DX], nd[k, DY] / f, TILE_STEPS, TILE_STEPS * f, 1, parts)


@njit(cache=True)
def _shade_level(normals, table, work, nd, recs, k, level, first, parts, pix):
    """Shade node ``k``'s level ``level`` into its records ``recs[k, first : first + parts]``
    (zeroed first; its pieces along the axis); returns the points shaded. Every sample of
    the reference is shaded here."""
    for q in range(first, first + parts):
        for c in range(REC):
            recs[k, q, c] = 0.0
    cells = _level_cells(nd, k, level, parts)
    n = _points(pix.win, cells, work)
    envmap = pix.look.mode == 0
    kind = int(nd[k, KIND])
    if kind == _BOTH:
        _directions(normals, pix.px, envmap, work, n)
        if envmap:
            _angles(work, n)
            _read_env(table, pix.look, work, n, recs, k, first)
        else:
            _read_phong(table, pix.look, work, n, recs, k, first)
        return n
    # Normals that do not change along a direction shade the same: one shading per line.
    m = _share(cells, kind, work, n)
    _directions(normals, pix.px, envmap, work, m)
    if envmap:
        _angles(work, m)
    _radiances(table, pix.look, work, m)
    _accumulate(work, n, recs, k, first)
    return n


@njit(cache=True)
def _grow(a, size):
    """``a`` with room for ``size`` rows (doubling), contents kept."""
    if size <= a.shape[0]:
        return a
    shape = (max(size, 2 * a.shape[0]),) + a.shape[1:]
    b = np.zeros(shape, a.dtype)
    b[:a.shape[0]] = a
    return b


@njit(cache=True)
def _node_axis(normals, x0, y0, sx, sy):
    """The axis (0: x, 1: y) along which the bilinear normals turn more across the node
    (probed on its 3 x 3 corners and midpoints; pieces of cells are bilinear)."""
    tx = 0.0
    ty = 0.0
    for a in range(3):
        for b in range(2):
            n1 = _bilinear_normal(normals, x0 + 0.5 * b * sx, y0 + 0.5 * a * sy)
            n2 = _bilinear_normal(normals, x0 + 0.5 * (b + 1) * sx, y0 + 0.5 * a * sy)
            tx += math.sqrt((n1[0] - n2[0]) ** 2 + (n1[1] - n2[1]) ** 2 + (n1[2] - n2[2]) ** 2)
            n1 = _bilinear_normal(normals, x0 + 0.5 * a * sx, y0 + 0.5 * b * sy)
            n2 = _bilinear_normal(normals, x0 + 0.5 * a * sx, y0 + 0.5 * (b + 1) * sy)
            ty += math.sqrt((n1[0] - n2[0]) ** 2 + (n1[1] - n2[1]) ** 2 + (n1[2] - n2[2]) ** 2)
    return 0.0 if tx >= ty else 1.0


@njit(cache=True)
def _set_kind_and_axis(normals, nd, k):
    """Node ``k``'s KIND (`_field_kind`) and AXIS: probed where its normals turn both ways,
    else the one direction they turn along (x for a constant node)."""
    sx, sy = TILE_STEPS * nd[k, DX], TILE_STEPS * nd[k, DY]
    kind = _field_kind(normals, nd[k, X0], nd[k, Y0], sx, sy)
    nd[k, KIND] = kind
    if kind == _BOTH:
        nd[k, AXIS] = _node_axis(normals, nd[k, X0], nd[k, Y0], sx, sy)
    else:
        nd[k, AXIS] = 1.0 if kind == _V_ONLY else 0.0


@njit(cache=True, inline="always")
def _total(recs, k, first, count):
    """The record of ``recs[k, first : first + count]`` together: sums added, maxima maxed."""
    t0 = t1 = t2 = t3 = tw = tn = top = 0.0
    for q in range(first, first + count):
        t0 += recs[k, q, 0]
        t1 += recs[k, q, 1]
        t2 += recs[k, q, 2]
        t3 += recs[k, q, 3]
        tw += recs[k, q, _SW]
        tn += recs[k, q, _SN]
        top = max(top, recs[k, q, _SMAX])
    return t0, t1, t2, t3, tw, tn, top


@njit(cache=True, inline="always")
def _change(old, new, c):
    """The change of the mean from record ``old`` to ``new`` (`_total` tuples) in channel
    ``c``: 0 if ``new`` has no point, its whole mean if ``old`` has none."""
    if new[_SW] <= 0.0:
        return 0.0
    m_old = old[c] / old[_SW] if old[_SW] > 0.0 else 0.0
    return new[c] / new[_SW] - m_old


@njit(cache=True)
def _finish(nd, recs, k, levels):
    """Node ``k`` from its records (``levels`` 3: levels 0, 1, 2; 2: levels 0, 1, its
    estimate level 1 and its error the one change): estimate, changes, brightest sample."""
    r0 = _total(recs, k, R0, 1)
    r1 = _total(recs, k, R1, 2)
    r2 = _total(recs, k, R2, 4) if levels == 3 else r1
    for c in range(LANES):
        nd[k, S0 + c] = r2[c]
        nd[k, DP0 + c] = _change(r0, r1, c)
        nd[k, DL0 + c] = _change(r1, r2, c) if levels == 3 else nd[k, DP0 + c]
    nd[k, WEIGHT] = r2[_SW]
    nd[k, VMAX] = max(r0[_SMAX], r1[_SMAX], r2[_SMAX])
    nd[k, LEAF] = 1.0
    nd[k, LEVELS] = levels
    nd[k, CW] = 0.25 if levels == 3 else 0.5


@njit(cache=True, inline="always")
def _set_gap(nd, k):
    """A possible hidden highlight of node ``k``: SEEN times its bound above its brightest sample."""
    nd[k, GAP] = max(0.0, SEEN * nd[k, TOP] - nd[k, VMAX]) if nd[k, WEIGHT] > 0.0 else 0.0


@njit(cache=True)
def _bounds(tab, pix, nd, k):
    """Bounds ``(low, top)`` on the environment node ``k``'s samples can read."""
    return node_bounds(tab.normals, pix.px, tab.mip_values, tab.mip_sizes, pix.pad, nd[k, X0], nd[k, Y0],
                       TILE_STEPS * nd[k, DX], TILE_STEPS * nd[k, DY])


@njit(cache=True)
def _root(tab, work, nd, recs, k, corner, pix, opt):
    """Root node ``k`` at ``corner = (x0, y0)`` (sides ``TILE_STEPS h``): its axis, levels 0
    and 1, its environment bounds, and level 2 unless the node is tame (module
    docstring). Returns the points shaded."""
    normals, table = tab.normals, tab.table
    h = opt.spacing
    nd[k, X0], nd[k, Y0] = corner
    nd[k, DX] = h
    nd[k, DY] = h
    nd[k, DEPTH] = 0.0
    _set_kind_and_axis(normals, nd, k)
    n = _shade_level(normals, table, work, nd, recs, k, 0, R0, 1, pix)
    n += _shade_level(normals, table, work, nd, recs, k, 1, R1, 2, pix)
    envmap = pix.look.mode == 0
    low, top = 0.0, tab.mip_values[0, tab.mip_values.shape[1] - 1]
    if opt.gap_test and envmap and recs[k, R1, _SW] + recs[k, R1 + 1, _SW] > 0.0:
        low, top = _bounds(tab, pix, nd, k)
    nd[k, TOP] = top
    if envmap and 0.0 < top <= opt.tame * low:
        _finish(nd, recs, k, 2)
    else:
        n += _shade_level(normals, table, work, nd, recs, k, 2, R2, 4, pix)
        _finish(nd, recs, k, 3)
    if opt.gap_test and envmap:
        _set_gap(nd, k)
    return n


@njit(cache=True)
def _deepen(tab, work, nd, recs, k, pix, opt):
    """A tame node ``k`` (levels 0, 1) with its level 2 added; returns the points shaded."""
    n = _shade_level(tab.normals, tab.table, work, nd, recs, k, 2, R2, 4, pix)
    r1 = _total(recs, k, R1, 2)
    r2 = _total(recs, k, R2, 4)
    for c in range(LANES):
        nd[k, DP0 + c] = nd[k, DL0 + c]
        nd[k, DL0 + c] = _change(r1, r2, c)
        nd[k, S0 + c] = r2[c]
    nd[k, WEIGHT] = r2[_SW]
    nd[k, VMAX] = max(nd[k, VMAX], r2[_SMAX])
    nd[k, LEVELS] = 3.0
    nd[k, CW] = 0.25
    if opt.gap_test and pix.look.mode == 0:
        _set_gap(nd, k)
    return n


@njit(cache=True)
def _child(tab, work, nd, recs, p, half, k, pix, opt):
    """Node ``k``: half ``half`` of node ``p`` along ``p``'s axis. Its level 0 is ``p``'s level 1
    on that half; keeping ``p``'s axis, its level 1 is ``p``'s level 2 there (its halves
    ``p``'s quarters); it shades the rest. Its environment bound is ``p``'s unless that
    leaves a possible hidden highlight (then its own). Returns the points shaded."""
    normals, table = tab.normals, tab.table
    along_x = nd[p, AXIS] == 0.0
    nd[k, DX] = 0.5 * nd[p, DX] if along_x else nd[p, DX]
    nd[k, DY] = nd[p, DY] if along_x else 0.5 * nd[p, DY]
    nd[k, X0] = nd[p, X0] + (half * TILE_STEPS * nd[k, DX] if along_x else 0.0)
    nd[k, Y0] = nd[p, Y0] + (0.0 if along_x else half * TILE_STEPS * nd[k, DY])
    nd[k, DEPTH] = nd[p, DEPTH] + 1.0
    _set_kind_and_axis(normals, nd, k)
    recs[k, R0] = recs[p, R1 + half]
    n = 0
    if nd[k, AXIS] == nd[p, AXIS]:
        recs[k, R1] = recs[p, R2 + 2 * half]
        recs[k, R1 + 1] = recs[p, R2 + 2 * half + 1]
    else:
        n += _shade_level(normals, table, work, nd, recs, k, 1, R1, 2, pix)
    n += _shade_level(normals, table, work, nd, recs, k, 2, R2, 4, pix)
    _finish(nd, recs, k, 3)
    # The child's cone is inside its parent's: the parent's bound holds, and is enough
    # when the child's brightest sample already reaches SEEN of it.
    nd[k, TOP] = nd[p, TOP]
    if opt.gap_test and pix.look.mode == 0:
        if nd[k, WEIGHT] > 0.0 and SEEN * nd[k, TOP] > nd[k, VMAX]:
            nd[k, TOP] = _bounds(tab, pix, nd, k)[1]
        _set_gap(nd, k)
    return n


@njit(cache=True, inline="always")
def _cell_weight(nd, k, h):
    """Node ``k``'s weight factor per first-lattice cell ``h^2``: its estimate's level has
    ``1 / CW`` points per ``dx dy`` (level 2: 4, level 1: 2)."""
    return nd[k, CW] * nd[k, DX] * nd[k, DY] / (h * h)


@njit(cache=True, inline="always")
def _node_error(nd, k):
    """Largest |change| of node ``k`` over channels and its last two pairs."""
    e = 0.0
    for c in range(LANES):
        e = max(e, abs(nd[k, DP0 + c]), abs(nd[k, DL0 + c]))
    return e


@njit(cache=True)
def _excess(nd, k, opt, wavg):
    """How far leaf ``k``'s weighted change -- or its possible hidden highlight (the
    brightest environment it could read above its brightest sample) over 4 TILE_STEPS, one of
    its columns along the axis -- exceeds its share of the tolerance (0: within it, not a
    leaf, or at the depth limit with all three levels). Shares: half the leaf's weight plus half the mean root
    weight of its area; they sum to ``tolerance`` times the pixel's weight."""
    if nd[k, LEAF] == 0.0 or nd[k, WEIGHT] <= 0.0 or (nd[k, DEPTH] >= opt.max_depth and nd[k, LEVELS] >= 3.0):
        return 0.0   # (the depth limit stops splits; a tame root may always get its level 2)
    h = opt.spacing
    area = nd[k, DX] * nd[k, DY] / (h * h)
    wb = nd[k, WEIGHT] * _cell_weight(nd, k, h)
    e = max(_node_error(nd, k), nd[k, GAP] / (4.0 * TILE_STEPS))
    return max(0.0, wb * e - opt.tolerance * 0.5 * (wb + wavg * area))


#: Entries of a pixel's error ledger ``led``: the weighted signed changes of the leaves
#: within OUTLIER of their share (both pairs, LANES each), then the loose terms (outliers'
#: |change| and hidden highlights) and the leaves' total weight.
_LOOSE = 2 * LANES
_WTOT = _LOOSE + 1
LEDGER = _WTOT + 1


@njit(cache=True)
def _book(nd, k, opt, wavg, sign, led):
    """Add (``sign`` 1) or remove (-1) leaf ``k``'s terms of the pixel's error estimate to
    the ledger ``led``: its weighted signed changes if they are within OUTLIER times its
    share of the tolerance (their quadrature noise cancels), else its weighted |change|
    (two half-resolved highlights must not cancel), plus its possible hidden highlight
    (``GAP`` / 4 TILE_STEPS). Adding also caches its excess (`_excess`) in EXC."""
    if sign > 0.0:
        nd[k, EXC] = _excess(nd, k, opt, wavg)
    if nd[k, LEAF] == 0.0 or nd[k, WEIGHT] <= 0.0:
        return
    h = opt.spacing
    area = nd[k, DX] * nd[k, DY] / (h * h)
    f = _cell_weight(nd, k, h) * nd[k, WEIGHT]
    led[_WTOT] += sign * f
    led[_LOOSE] += sign * f * nd[k, GAP] / (4.0 * TILE_STEPS)
    e = _node_error(nd, k)
    if f * e > OUTLIER * opt.tolerance * 0.5 * (f + wavg * area):
        led[_LOOSE] += sign * f * e
    else:
        for c in range(LANES):
            led[c] += sign * f * nd[k, DP0 + c]
            led[LANES + c] += sign * f * nd[k, DL0 + c]


@njit(cache=True, inline="always")
def _ledger_error(led):
    """The pixel's error estimate from its ledger: the larger signed sum (max over channels
    and the two pairs) plus the loose terms, over the leaves' weight."""
    e = 0.0
    for c in range(2 * LANES):
        e = max(e, abs(led[c]))
    return (e + led[_LOOSE]) / led[_WTOT]


@njit(cache=True)
def _pixel_error(nd, used, opt, wavg):
    """The pixel's error estimate from its leaves (`_book` over all of them)."""
    led = np.zeros(LEDGER)
    exc = nd[0, EXC] if used > 0 else 0.0
    for k in range(used):
        exc = nd[k, EXC]
        _book(nd, k, opt, wavg, 1.0, led)
        nd[k, EXC] = exc
    return _ledger_error(led)


@njit(cache=True)
def _split_round(tab, work, nd, recs, led, used, total, wavg, pix, opt):
    """One refinement round: the leaves within SELECT of the worst excess, worst first,
    are split in two (a tame root gets its level 2 instead), the ledger ``led`` kept up.
    Returns ``(nd, recs, used, total, deepest, state)``: ``state`` 0 = refined some,
    1 = nothing to refine, 2 = the sample cap stopped it."""
    worst = 0.0
    for k in range(used):
        worst = max(worst, nd[k, EXC])
    if worst == 0.0:
        return nd, recs, used, total, 0, 1
    sel = np.empty(used, np.int64)
    exc = np.empty(used)
    ns = 0
    for k in range(used):
        if nd[k, EXC] > 0.0 and nd[k, EXC] >= SELECT * worst:
            sel[ns] = k
            exc[ns] = -nd[k, EXC]
            ns += 1
    order = np.argsort(exc[:ns], kind="mergesort")
    deepest = 0
    for o in range(ns):
        k = sel[order[o]]
        # Level 2 has twice level 1's points; two children's level 2, twice level 2's.
        more = 2.0 * _total(recs, k, R1, 2)[_SN] if nd[k, LEVELS] < 3.0 else 2.0 * _total(recs, k, R2, 4)[_SN]
        if total + more > opt.max_samples:
            return nd, recs, used, total, deepest, 2
        _book(nd, k, opt, wavg, -1.0, led)
        if nd[k, LEVELS] < 3.0:
            total += _deepen(tab, work, nd, recs, k, pix, opt)
            _book(nd, k, opt, wavg, 1.0, led)
            continue
        nd = _grow(nd, used + 2)
        recs = _grow(recs, used + 2)
        nd[k, LEAF] = 0.0
        nd[k, EXC] = 0.0
        for half in range(2):
            total += _child(tab, work, nd, recs, k, half, used + half, pix, opt)
            _book(nd, used + half, opt, wavg, 1.0, led)
        deepest = max(deepest, int(nd[k, DEPTH]) + 1)
        used += 2
    return nd, recs, used, total, deepest, 0


@njit(cache=True)
def _estimate(nd, used, h, out, n):
    """``out[n]``: the pixel's radiance, the leaves' estimates' sums over their weights."""
    C = out.shape[1]
    wtot = 0.0
    for c in range(C):
        out[n, c] = 0.0
    for k in range(used):
        if nd[k, LEAF] > 0.0 and nd[k, WEIGHT] > 0.0:
            f = _cell_weight(nd, k, h)
            wtot += nd[k, WEIGHT] * f
            for c in range(C):
                out[n, c] += nd[k, S0 + c] * f
    for c in range(C):
        out[n, c] /= wtot


@njit(cache=True)
def _pixel_scalars(shape, sh, px, Jn, st, sigma):
    """A pixel's `_Pix`: frame ``px``, footprint ``Jn (2, 2)`` at ``st = (s, t)`` on a map of
    ``shape = (H, W)``, under the shader ``sh``."""
    H, Wn = shape
    R = WINDOW * sigma
    # The lookup's blur beyond level 0 spreads the map's maxima by its kernel's cut.
    pad = 0.0
    if sh.mode == 0 and px.ray_var > 0.0 and 1.0 / px.ray_var < sh.env_kappa0:
        x = 0.5 * math.log2(sh.env_kappa0 * px.ray_var)
        pad = math.sqrt(2.0 * CUT * 4.0 ** (math.floor(x) + 1.0) / sh.env_kappa0)
    s, t = st
    u0 = (s - math.floor(s)) * Wn - 0.5
    w0 = (t - math.floor(t)) * H - 0.5
    a, b, c, d = Jn[0, 0], Jn[0, 1], Jn[1, 0], Jn[1, 1]
    det = a * d - b * c
    ia, ib, ic, idd = d / det, -b / det, -c / det, a / det
    win = _Window(u0, w0, ia * ia + ic * ic, ia * ib + ic * idd, ib * ib + idd * idd, R, 1.0 / (2.0 * sigma * sigma))
    return _Pix(px, look_of(sh, px), win, pad)


@njit(cache=True)
def _root_meets_window(win, x0, y0, side):
    """Whether the square ``[x0, x0 + side]^2`` meets the window ``|J^-1 (p - c)| <= R``: the
    smallest quadratic form over the square (its inside, else its edges) is at most R^2."""
    u0, w0, m00, m01, m11, R, _inv = win
    if x0 <= u0 <= x0 + side and y0 <= w0 <= y0 + side:
        return True
    best = np.inf
    for e in range(4):
        # Edge e: p(t) = p0 + t d, t in [0, 1]; q(t) = quadratic in t, minimised in closed form.
        px0 = x0 + (side if e == 1 else 0.0) - u0
        py0 = y0 + (side if e == 2 else 0.0) - w0
        ddx = side if e % 2 == 0 else 0.0
        ddy = side if e % 2 == 1 else 0.0
        qa = m00 * ddx * ddx + 2.0 * m01 * ddx * ddy + m11 * ddy * ddy
        qb = m00 * px0 * ddx + m01 * (px0 * ddy + py0 * ddx) + m11 * py0 * ddy
        t = min(max(-qb / qa, 0.0), 1.0) if qa > 0.0 else 0.0
        qx = px0 + t * ddx
        qy = py0 + t * ddy
        best = min(best, m00 * qx * qx + 2.0 * m01 * qx * qy + m11 * qy * qy)
    return best <= R * R


@njit(cache=True, nogil=True)
def tiled_kernel(tab, pix_in, fr, sh, opt, out, lo, hi):
    """The tiled converged reference (module docstring) of pixels ``lo..hi-1`` of ``pix_in``
    (`TilePixels`) with frames ``fr`` (`fourtex.bump.shading._Frames`) under the shader
    ``sh`` and the tables ``tab`` (:func:`kernel_tables`), options ``opt`` (`TileOptions`),
    into the rows of ``out`` (`TileOutputs`).

    Roots are the TILE_STEPS x TILE_STEPS-point tiles of the first lattice that meet the
    window; while the pixel's error estimate exceeds the tolerance, rounds refine the
    leaves whose excess is within SELECT of the worst (`_split_round`), up to the depth
    and the sample cap. Pixels run one after the other: the result of each depends on
    its own inputs only, so any split into row ranges gives the same bits.
    """
    h = opt.spacing
    T = TILE_STEPS * h
    shape = (tab.normals.shape[0], tab.normals.shape[1])
    work = np.empty((WORK_ROWS, MAX_POINTS))
    for n in range(lo, hi):
        px = _pixel(fr, n)
        pix = _pixel_scalars(shape, sh, px, pix_in.J[n], (pix_in.s[n], pix_in.t[n]), opt.sigma)
        win = pix.win
        hu = win.R * math.sqrt(pix_in.J[n, 0, 0] ** 2 + pix_in.J[n, 0, 1] ** 2)
        hv = win.R * math.sqrt(pix_in.J[n, 1, 0] ** 2 + pix_in.J[n, 1, 1] ** 2)
        ax = int(math.floor((win.u0 - hu) / T))
        by = int(math.floor((win.w0 - hv) / T))
        nx = int(math.floor((win.u0 + hu) / T)) - ax + 1
        nt = nx * (int(math.floor((win.w0 + hv) / T)) - by + 1)
        nd = np.zeros((nt + 64, NODE_FIELDS))
        recs = np.zeros((nt + 64, RECORDS, REC))
        used = 0
        total = 0
        wtot = 0.0
        for k in range(nt):
            corner = ((ax + k % nx) * T, (by + k // nx) * T)
            if not _root_meets_window(win, corner[0], corner[1], T):
                continue
            total += _root(tab, work, nd, recs, used, corner, pix, opt)
            if nd[used, WEIGHT] > 0.0:
                wtot += nd[used, WEIGHT] * _cell_weight(nd, used, h)
                used += 1
        out.samples[n] = total
        if used == 0:
            out.samples[n] = 0
            continue
        wavg = wtot / used
        led = np.zeros(LEDGER)
        for k in range(used):
            _book(nd, k, opt, wavg, 1.0, led)
        deepest = 0
        cap = 0
        while _ledger_error(led) > opt.tolerance:
            nd, recs, used, total, d, state = _split_round(tab, work, nd, recs, led, used, total, wavg, pix, opt)
            deepest = max(deepest, d)
            if state == 2:
                cap = 1
            if state != 0:
                break
        _estimate(nd, used, h, out.radiance, n)
        out.error[n] = _pixel_error(nd, used, opt, wavg)
        out.depth[n] = deepest
        out.samples[n] = total
        out.capped[n] = cap


def new_outputs(n: int, channels: int) -> TileOutputs:
    """Zeroed `TileOutputs` for ``n`` pixels."""
    return TileOutputs(np.zeros((n, channels)), np.zeros(n), np.zeros(n, np.int64), np.zeros(n, np.int64),
                       np.zeros(n, np.int64))


def kernel_tables(normals: np.ndarray, sh, mip: MaxMip) -> _Tables:
    """The `_Tables` of a normal map's level-0 normals under the shader ``sh``
    (:class:`fourtex.bump.shading._Shader`) and the environment's mips ``mip``: its
    radiance table padded with zero channels to LANES (a Phong light's colour as one row)."""
    if sh.mode == 0:
        table = np.zeros((sh.env_data.shape[0], LANES))
        table[:, :sh.env_data.shape[1]] = sh.env_data
    else:
        table = np.zeros((1, LANES))
        table[0, :sh.light_color.shape[0]] = sh.light_color
    values, sizes = pack_mip(mip)
    return _Tables(np.ascontiguousarray(normals, dtype=np.float64), table, values, sizes)
