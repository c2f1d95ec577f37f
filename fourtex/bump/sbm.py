"""Super Bump Mapping pre-processing: multi-vector normal pyramids by competitive learning.

For every texel of every level L >= 1 the level-0 normals under it (its *block*) are
summarised by up to ``k_L`` exemplar groups (docs/design.md §10, thesis figure 169, after Cant &
Langensiepen and Kohonen). Each group gives a unit mean direction, a weight (its share of
the block) and a spread ``Q = 1 - |mean|``.

Blocks
------
Level sizes are ``W_L = max(1, W >> L)``, ``H_L = max(1, H >> L)`` for ``L = 0 .. Lmax``
(the first level that is 1x1). Level-L column ``i`` covers level-0 columns
``floor(i W / W_L) <= x < floor((i + 1) W / W_L)``, rows likewise: the blocks of a level
tile the map exactly (every level-0 texel is in exactly one block per level), each block
holds at least ``2^L`` texels along the larger axis, and for power-of-two sizes they are
the usual ``2^L x 2^L`` squares. Odd sizes give blocks that differ by one texel.

Learning (per texel, all texels of a level in one numba call)
-------------------------------------------------------------
1. A per-texel generator is seeded from ``(seed, level, texel index)`` (splitmix64), so
   results do not depend on thread count or scheduling.
2. The block is visited in a seeded random order until ``k`` distinct vectors are found
   (``k = min(k_L, distinct vectors in the block)``): they are the initial exemplars.
   Distinct means told apart by dot products (``1 - dot > 1e-15``, i.e. more than about
   4.5e-8 rad apart); closer vectors would tie for every vector they meet.
   (**Beyond the thesis**, issue 24) Exemplars 1..k-1 are then moved, in turn, to the
   learning vector farthest from those chosen so far (largest ``1 - max dot``, lowest
   index on ties; a farthest-point start), so a block's few distinct outliers start with
   an exemplar of their own instead of being found by replacement cycles later.
3. Learning set: the whole block, or for blocks larger than ``max_samples`` a seeded random
   sample of that many vectors that contains the initial exemplars (**beyond the thesis**:
   bounds the time of the top levels, which hold the whole map). All vectors of the block
   are still grouped at the end.
4. Each cycle visits the learning set in a fresh seeded order. The winner (largest dot
   product, lowest index on ties) moves toward the vector by ``alpha``; with a
   ``neighbourhood`` (default 0 since issue 24; the thesis's 0.1) every other exemplar j
   by ``alpha * neighbourhood / |j - winner|``; exemplars are renormalised.
   An exemplar that won no visit is replaced by the worst-matched vector (largest
   ``1 - max dot`` over the other exemplars); if even that vector is matched to rounding
   (vectors that differ in their bits but not in any dot product), it is retired. Then
   every vector is assigned to its closest exemplar; if the mean quantisation error
   ``1 - dot`` fell by less than 5 %, ``alpha *= alpha_decay``. Learning stops when at
   most 5 % of the assignments changed (**beyond the thesis**: none), nothing was
   replaced and no group is empty, or after ``max_cycles`` cycles.
5. All block vectors are grouped by their closest final exemplar. Group direction =
   normalised mean (the first member if all members are identical, giving Q = 0 exactly;
   the exemplar if the mean vanishes, e.g. antipodal pairs with Q = 1), weight =
   members / block size, Q = 1 - |mean|, and (**beyond the thesis**) the members'
   covariance across the direction, ``(E[(n.t)^2], E[(n.t)(n.b)], E[(n.b)^2])`` in the
   basis of :func:`frame` -- the group's shape, e.g. one eigenvalue for an arc of normals
   (0 when Q = 0). Slots are ordered by decreasing weight (ties by exemplar index);
   unused slots hold weight 0, Q 0, covariance 0 and direction (0, 0, 1).
   (**Beyond the thesis**, issue 24; continuous learning only) A group more than half of
   whose members are one vector bit for bit -- a flat region, where the field is its
   texels' normal exactly -- keeps just those as a point mass (Q = 0); its other members
   join their closest group that is not one (:func:`_point_masses`).

Level 0 is the input normals themselves (one slot, weight 1, Q 0). With
``learn_from = "continuous"`` (the default since issue 9) the "block vectors" of levels
>= 1 are the bilinear field on P x P equal sub-cells per texel of the block
(:mod:`fourtex.bump.continuous`), so weights are area shares of the continuous field.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from fourtex._kernels.frames import frame
from fourtex._kernels.rng import mix64, rand_below
from fourtex.bump.continuous import bilinear_field, field_subsamples
from fourtex.bump.normals import clean_normals
from fourtex.core.levels import block_bounds, level_sizes
from fourtex.core.params import DEFAULT_MAX_CYCLES, DEFAULT_MAX_SAMPLES, DEFAULT_NEIGHBOURHOOD, SBMParams
from fourtex.formats.sbmfile import SBMLevel

#: Smallest ``1 - r`` used by `vmf_kappa`, so kappa stays finite (<= ~1e12) at r = 1.
KAPPA_MIN_ONE_MINUS_R = 1e-12


#: Quantisation errors ``1 - dot`` at or below this are rounding: 1 - cos(theta) ~ theta^2/2
#: falls below 10 ulps of 1.0 for theta < 4.5e-8 rad, where dot products cannot tell the
#: vectors apart (a dead exemplar is then retired instead of replaced).
_INDISTINCT = 1e-15

#: The mean quantisation error "stopped falling" when a cycle lowers it by less than this
#: fraction. Measured on a 1024^2 noise normal map and a tiled flower map (levels 3-7):
#: 0.05 instead of 0.001 cuts the cycles by about 30 % and changes the mean Q by < 0.2 %.
_STALL = 0.05

#: Learning has settled when a cycle moved at most this fraction of the learning set to
#: another group (beyond the thesis, which waits for none: the last cycles only trade
#: vectors on a boundary). Issue 24, on benchmarks/sbm.py's 1024² map: 5 % took level 3's
#: mean cycles from 8.3 to 4.8, 10 % to 3.4 (levels 4-10 about 8 -> 5 -> 4); the bump rows
#: of both scenes' and a held-out map's central 48² crops moved by at most 0.0007 from 5 %
#: to 10 %, against floors of 0.007-0.008 (docs/choices.md "Issue 24").
_SETTLED = 0.10


@dataclass
class SBMResult:
    """A Super Bump Mapping pyramid in memory.

    Attributes
    ----------
    levels : list of SBMLevel
        Level 0 first (float32 arrays, exactly what an SBM file stores).
    params : SBMParams
        The parameters that made it.
    stats : list of dict
        Per level: ``level``, ``width``, ``height``, ``k``, ``seconds``, ``cycles_mean``,
        ``cycles_max``, ``capped`` (texels that stopped at ``max_cycles``).
    n_replaced : int
        Input normals that were zero or non-finite and replaced by (0, 0, 1).
    """

    levels: list
    params: SBMParams
    stats: list = field(default_factory=list)
    n_replaced: int = 0


# --------------------------------------------------------------------------- kernels


class _Learning(NamedTuple):
    """The learning parameters of one level, as the kernels read them.

    Attributes
    ----------
    k : int
        Exemplar slots per texel (the requested ``k``, at most the largest block).
    seed : numpy.uint64
        The pyramid's seed.
    level : int
        The level (part of every texel's seed).
    max_cycles : int
        Cycle cap per texel.
    max_samples : int
        Largest learning set, vectors.
    alpha : float
        Initial learning rate.
    decay : float
        Factor on the rate when the mean quantisation error stalls.
    neighbourhood : float
        Rate factor of the other exemplars: ``alpha * neighbourhood / |j - winner|``.
    point_masses : bool
        Keep a group's majority of identical vectors apart as a point mass (step 5).
    """

    k: int
    seed: np.uint64
    level: int
    max_cycles: int
    max_samples: int
    alpha: float
    decay: float
    neighbourhood: float
    point_masses: bool


class _Block(NamedTuple):
    """The level-0 texels under one texel (its block).

    Attributes
    ----------
    y0, y1 : int
        Rows ``y0 <= y < y1`` of the level-0 map.
    x0, x1 : int
        Columns ``x0 <= x < x1``.
    """

    y0: int
    y1: int
    x0: int
    x1: int


class _Groups(NamedTuple):
    """Exemplar groups: of a level, shapes ``(H_L, W_L, slots, ...)``; of a texel, ``(slots, ...)``.

    Attributes
    ----------
    direction : ndarray (..., slots, 3) float32
        Unit mean direction; unused slots (0, 0, 1).
    weight : ndarray (..., slots) float32
        Share of the block's texels; unused slots 0.
    spread : ndarray (..., slots) float32
        ``Q = 1 - |mean|``.
    covariance : ndarray (..., slots, 3) float32
        ``(E[(n.t)^2], E[(n.t)(n.b)], E[(n.b)^2])`` in the basis of :func:`frame`.
    """

    direction: np.ndarray
    weight: np.ndarray
    spread: np.ndarray
    covariance: np.ndarray


class _Scratch(NamedTuple):
    """One thread's work arrays, reused texel after texel (``n``: vectors of the largest
    block, ``m = min(n, max_samples)``, ``k`` the slots).

    Attributes
    ----------
    perm : ndarray (n,) int64
        Block indices (row-major in the block); the learning set first.
    sv : ndarray (m, 3) float64
        The learning-set vectors.
    order : ndarray (m,) int64
        Visit order of one cycle.
    memb : ndarray (m,) int64
        Each learning vector's exemplar at the last assignment (-1: none yet).
    ex : ndarray (k, 3) float64
        The exemplars (unit vectors).
    cnt : ndarray (k,) int64
        Wins in a cycle, then members per exemplar.
    sums : ndarray (k, 3) float64
        Sum of each group's members.
    mom : ndarray (k, 6) float64
        Second moments of each group's members: xx, xy, xz, yy, yz, zz.
    fv : ndarray (k, 3) float64
        Each group's first member.
    used : ndarray (k,) bool
        Group already written to a slot.
    same : ndarray (k,) bool
        Every member of the group equals its first (bit for bit).
    rates : ndarray (k,) float64
        Step of an exemplar ``d`` places from the winner (``d = 0``: the winner).
    state : ndarray (1,) uint64
        The texel's splitmix64 stream.
    chunk : ndarray (4, _CHUNK) float64
        A chunk of vectors (x, y, z rows) and their best dots.
    cwin : ndarray (_CHUNK,) int64
        Their winners.
    cand : ndarray (k, 3) float64
        Each group's majority candidate (Boyer-Moore vote over its members).
    votes : ndarray (k, 2) int64
        The candidate's votes, then its members equal to it.
    near : ndarray (m,) float64
        Each learning vector's best dot with the exemplars chosen so far (step 2b).
    """

    perm: np.ndarray
    sv: np.ndarray
    order: np.ndarray
    memb: np.ndarray
    ex: np.ndarray
    cnt: np.ndarray
    sums: np.ndarray
    mom: np.ndarray
    fv: np.ndarray
    used: np.ndarray
    same: np.ndarray
    rates: np.ndarray
    state: np.ndarray
    chunk: np.ndarray
    cwin: np.ndarray
    cand: np.ndarray
    votes: np.ndarray
    near: np.ndarray


@njit(cache=True, inline="always")
def _new_scratch(n, m, k):
    """Work arrays for blocks of up to ``n`` vectors, learning sets of ``m``, ``k`` exemplars."""
    return _Scratch(np.empty(n, np.int64), np.empty((m, 3)), np.empty(m, np.int64), np.empty(m, np.int64),
                    np.empty((k, 3)), np.empty(k, np.int64), np.empty((k, 3)), np.empty((k, 6)),
                    np.empty((k, 3)), np.empty(k, np.bool_), np.empty(k, np.bool_), np.empty(k),
                    np.empty(1, np.uint64), np.empty((4, _CHUNK)), np.empty(_CHUNK, np.int64), np.empty((k, 3)),
                    np.empty((k, 2), np.int64), np.empty(m))


@njit(cache=True, inline="always")
def _winner(ex, k, vx, vy, vz):
    best = -np.inf
    w = 0
    for e in range(k):
        d = ex[e, 0] * vx + ex[e, 1] * vy + ex[e, 2] * vz
        gt = d > best
        w = e if gt else w
        best = d if gt else best
    return w, best


#: Vectors per chunk of the assignment and grouping passes (their winners are found for
#: a chunk at once, exemplar by exemplar: a loop over the chunk vectorises).
_CHUNK = 64


@njit(cache=True, inline="always")
def _chunk_winners(ex, k, xs, ys, zs, m, cbest, cwin):
    """Winners of the ``m`` vectors ``(xs, ys, zs)[:m]`` among ``k`` exemplars (largest dot, lowest
    index on ties: as `_winner`) into ``cwin``, their dots into ``cbest``."""
    for i in range(m):
        cbest[i] = -np.inf
        cwin[i] = 0
    for e in range(k):
        e0, e1, e2 = ex[e, 0], ex[e, 1], ex[e, 2]
        for i in range(m):
            d = e0 * xs[i] + e1 * ys[i] + e2 * zs[i]
            gt = d > cbest[i]
            cwin[i] = e if gt else cwin[i]
            cbest[i] = d if gt else cbest[i]


@njit(cache=True, inline="always")
def _swap(a, i, j):
    t = a[i]
    a[i] = a[j]
    a[j] = t


@njit(cache=True, inline="always")
def _copy3(dst, i, src, j):
    dst[i, 0] = src[j, 0]
    dst[i, 1] = src[j, 1]
    dst[i, 2] = src[j, 2]


@njit(cache=True, inline="always")
def _block_vector(normals, blk, p):
    """Vector ``p`` of the block (row-major within it)."""
    bw = blk.x1 - blk.x0
    r = blk.y0 + p // bw
    c = blk.x0 + p % bw
    return normals[r, c, 0], normals[r, c, 1], normals[r, c, 2]


@njit(cache=True, inline="always")
def _is_new(ex, found, vx, vy, vz):
    """True when v is distinct from the first ``found`` exemplars."""
    for e in range(found):  # noqa: SIM110 -- numba compiles the loop, not all() over a generator
        # "Distinct" as dot products see it: bitwise-different vectors closer
        # than ~4.5e-8 rad would tie for every vector and never both win.
        if 1.0 - (ex[e, 0] * vx + ex[e, 1] * vy + ex[e, 2] * vz) <= _INDISTINCT:
            return False
    return True


@njit(cache=True, inline="always")
def _seed_exemplars(normals, blk, n, ns, k_req, perm, ex, state):
    """Step 2: shuffle the block; the first ``k_req`` distinct vectors become the exemplars ``ex``.

    A lazy Fisher-Yates shuffle of ``perm`` (stream ``state``): it stops once the
    learning-set prefix (``ns`` entries) is shuffled and ``k_req`` distinct vectors were
    met (they move to the front). Returns the exemplar count ``k <= k_req``.
    """
    for i in range(n):
        perm[i] = i
    found = 0
    i = 0
    while i < n and (found < k_req or i < ns):
        _swap(perm, i, i + rand_below(state, n - i))
        if found < k_req:
            vx, vy, vz = _block_vector(normals, blk, perm[i])
            if _is_new(ex, found, vx, vy, vz):
                ex[found, 0] = vx
                ex[found, 1] = vy
                ex[found, 2] = vz
                _swap(perm, found, i)
                found += 1
        i += 1
    return found


@njit(cache=True, inline="always")
def _learning_set(normals, blk, ns, perm, sv, memb):
    """Step 3: gather the learning set (the shuffled prefix ``perm`` of the block) into ``sv``;
    no memberships yet."""
    for p in range(ns):
        sv[p, 0], sv[p, 1], sv[p, 2] = _block_vector(normals, blk, perm[p])
        memb[p] = -1


@njit(cache=True, inline="always")
def _spread_exemplars(sv, ns, ex, k, near):
    """Step 2b: exemplars 1..k-1 become, in turn, the learning vector farthest from those
    chosen so far (largest ``1 - max dot``, lowest index on ties; ``near (ns,)`` scratch:
    each vector's best dot so far); exemplar 0, the first distinct vector met, stays. Where
    no learning vector is farther than rounding, the seeded exemplar stays."""
    for p in range(ns):
        near[p] = ex[0, 0] * sv[p, 0] + ex[0, 1] * sv[p, 1] + ex[0, 2] * sv[p, 2]
    for i in range(1, k):
        far = -1
        fd = _INDISTINCT
        for p in range(ns):
            if 1.0 - near[p] > fd:
                fd = 1.0 - near[p]
                far = p
        if far >= 0:
            _copy3(ex, i, sv, far)
        for p in range(ns):
            d = ex[i, 0] * sv[p, 0] + ex[i, 1] * sv[p, 1] + ex[i, 2] * sv[p, 2]
            near[p] = d if d > near[p] else near[p]


@njit(cache=True, inline="always")
def _shuffle(order, ns, state):
    """A fresh seeded visit order of the learning set (Fisher-Yates)."""
    for p in range(ns):
        order[p] = p
    for p in range(ns - 1, 0, -1):
        _swap(order, p, rand_below(state, p + 1))


@njit(cache=True, inline="always")
def _step_toward(ex, e, rate, vx, vy, vz):
    """Move exemplar ``e`` by ``rate`` toward v and renormalise it."""
    ax = ex[e, 0] + rate * (vx - ex[e, 0])
    ay = ex[e, 1] + rate * (vy - ex[e, 1])
    az = ex[e, 2] + rate * (vz - ex[e, 2])
    l2 = ax * ax + ay * ay + az * az
    dl = 1.0 - l2
    if abs(dl) < 1e-3:
        # Small steps (most of them): 1/sqrt(l2) by its series about 1
        # (error < 1e-9) and one Newton step (error < 1e-17), no divide.
        inv = 1.0 + dl * (0.5 + 0.375 * dl)
        inv = inv * (1.5 - 0.5 * l2 * inv * inv)
    elif l2 > 1e-24:
        inv = 1.0 / np.sqrt(l2)
    else:
        return  # a step onto the antipode would lose the direction
    ex[e, 0] = ax * inv
    ex[e, 1] = ay * inv
    ex[e, 2] = az * inv


@njit(cache=True, inline="always")
def _visit(order, sv, ex, cnt, rates, k, ns, alpha, nb):
    """Step 4a: visit the learning set ``sv`` in ``order``; winners and neighbours among the
    exemplars ``ex`` move (steps ``rates``). Counts wins into ``cnt``."""
    for e in range(k):
        cnt[e] = 0
    rates[0] = alpha
    for d in range(1, k):
        rates[d] = alpha * nb / d
    for q in range(ns):
        p = order[q]
        vx = sv[p, 0]
        vy = sv[p, 1]
        vz = sv[p, 2]
        w, _best = _winner(ex, k, vx, vy, vz)
        cnt[w] += 1
        if nb == 0.0:   # the default: only the winner moves
            _step_toward(ex, w, alpha, vx, vy, vz)
            continue
        for e in range(k):
            _step_toward(ex, e, rates[abs(e - w)], vx, vy, vz)


@njit(cache=True, inline="always")
def _worst_matched(ex, sv, k, ns, skip):
    """The learning vector farthest (largest ``1 - max dot``) from every exemplar but ``skip``."""
    worst = 0
    werr = -np.inf
    for p in range(ns):
        best = -np.inf
        for f in range(k):
            if f != skip:
                d = ex[f, 0] * sv[p, 0] + ex[f, 1] * sv[p, 1] + ex[f, 2] * sv[p, 2]
                if d > best:
                    best = d
        if 1.0 - best > werr:
            werr = 1.0 - best
            worst = p
    return worst, werr


@njit(cache=True, inline="always")
def _replace_dead(ex, sv, cnt, k, ns):
    """Step 4b: an exemplar that won nothing takes the worst-matched vector, or is retired
    when every vector is matched to rounding. Returns ``(k, replacements)``."""
    nrep = 0
    e = 0
    while e < k:
        if cnt[e] != 0:
            e += 1
            continue
        worst, werr = _worst_matched(ex, sv, k, ns, e)
        nrep += 1
        if werr > _INDISTINCT:
            _copy3(ex, e, sv, worst)
            e += 1
        else:
            # Every vector already matches another exemplar to rounding (e.g. normals
            # 1e-31 apart: distinct bits, equal dot products): retire this one.
            k -= 1
            _copy3(ex, e, ex, k)
            cnt[e] = cnt[k]
    return k, nrep


@njit(cache=True, inline="always")
def _assign(ex, sv, cnt, memb, k, ns, chunk, cwin):
    """Step 4c: every learning vector to its closest exemplar (``memb``; counts into ``cnt``),
    a chunk of vectors at a time (``chunk``, ``cwin``: scratch).

    Returns ``(changed, error, empty)``: assignments that changed, the summed quantisation
    error ``1 - dot``, and whether some exemplar got no vector.
    """
    for e in range(k):
        cnt[e] = 0
    changed = 0
    err = 0.0
    for base in range(0, ns, _CHUNK):
        m = min(_CHUNK, ns - base)
        for i in range(m):
            chunk[0, i] = sv[base + i, 0]
            chunk[1, i] = sv[base + i, 1]
            chunk[2, i] = sv[base + i, 2]
        _chunk_winners(ex, k, chunk[0], chunk[1], chunk[2], m, chunk[3], cwin)
        for i in range(m):
            w = cwin[i]
            cnt[w] += 1
            err += 1.0 - chunk[3, i]
            if memb[base + i] != w:
                memb[base + i] = w
                changed += 1
    empty = False
    for e in range(k):
        if cnt[e] == 0:
            empty = True
    return changed, err, empty


@njit(cache=True, inline="always")
def _gather_groups(normals, blk, k, ex, sc):
    """Step 5a: every vector of the block to its closest exemplar ``ex``; per group in the
    scratch ``sc`` the member count ``cnt``, sum ``sums``, second moments ``mom``, first
    member ``fv``, whether all members are one vector (``same``), a majority candidate
    (``cand``, ``votes[:, 0]``: a Boyer-Moore vote) and each vector's group (``perm``, in
    block order); no group ``used`` yet."""
    cnt, sums, mom, fv, same, used = sc.cnt, sc.sums, sc.mom, sc.fv, sc.same, sc.used
    chunk, cwin, cand, votes, win = sc.chunk, sc.cwin, sc.cand, sc.votes, sc.perm
    for e in range(k):
        cnt[e] = 0
        sums[e, 0] = 0.0
        sums[e, 1] = 0.0
        sums[e, 2] = 0.0
        for m in range(6):
            mom[e, m] = 0.0
        same[e] = True
        used[e] = False
        votes[e, 0] = 0
        votes[e, 1] = 0
    bw = blk.x1 - blk.x0
    for r in range(blk.y0, blk.y1):
        for c0 in range(blk.x0, blk.x1, _CHUNK):
            m = min(_CHUNK, blk.x1 - c0)
            for i in range(m):
                chunk[0, i] = normals[r, c0 + i, 0]
                chunk[1, i] = normals[r, c0 + i, 1]
                chunk[2, i] = normals[r, c0 + i, 2]
            _chunk_winners(ex, k, chunk[0], chunk[1], chunk[2], m, chunk[3], cwin)
            for i in range(m):
                vx = chunk[0, i]
                vy = chunk[1, i]
                vz = chunk[2, i]
                w = cwin[i]
                win[(r - blk.y0) * bw + c0 - blk.x0 + i] = w
                if cnt[w] == 0:
                    fv[w, 0] = vx
                    fv[w, 1] = vy
                    fv[w, 2] = vz
                elif same[w] and (fv[w, 0] != vx or fv[w, 1] != vy or fv[w, 2] != vz):
                    same[w] = False
                if votes[w, 0] == 0:
                    cand[w, 0] = vx
                    cand[w, 1] = vy
                    cand[w, 2] = vz
                    votes[w, 0] = 1
                elif cand[w, 0] == vx and cand[w, 1] == vy and cand[w, 2] == vz:
                    votes[w, 0] += 1
                else:
                    votes[w, 0] -= 1
                cnt[w] += 1
                _accumulate(sums, mom, w, vx, vy, vz, 1.0)


@njit(cache=True, inline="always")
def _accumulate(sums, mom, w, vx, vy, vz, sign):
    """Add (``sign`` 1) or remove (-1) vector v to group ``w``'s sums and second moments."""
    sums[w, 0] += sign * vx
    sums[w, 1] += sign * vy
    sums[w, 2] += sign * vz
    mom[w, 0] += sign * (vx * vx)
    mom[w, 1] += sign * (vx * vy)
    mom[w, 2] += sign * (vx * vz)
    mom[w, 3] += sign * (vy * vy)
    mom[w, 4] += sign * (vy * vz)
    mom[w, 5] += sign * (vz * vz)


@njit(cache=True, inline="always")
def _point_masses(normals, blk, k, ex, sc):
    """Step 5b (continuous learning): a group more than half of whose members are one
    vector bit for bit (a flat region: the field there is its texels' normal exactly)
    keeps just those, as a point mass (Q = 0); its other members join their closest
    group that is not one. Without it the thin ramp of in-between normals at a flat
    region's edge joins the flat group, whose single lobe then spreads the flat part's
    sharp reflection (docs/choices.md, "Issue 24"). Nothing changes where no group is
    a point mass or every group is one."""
    cnt, sums, mom, fv, same, cand, votes, win = sc.cnt, sc.sums, sc.mom, sc.fv, sc.same, sc.cand, sc.votes, sc.perm
    bw = blk.x1 - blk.x0
    any_cand = False
    for e in range(k):
        any_cand = any_cand or (not same[e] and votes[e, 0] > 0)
    if not any_cand:
        return
    for r in range(blk.y0, blk.y1):
        for c in range(blk.x0, blk.x1):
            w = win[(r - blk.y0) * bw + c - blk.x0]
            if not same[w] and votes[w, 0] > 0 and normals[r, c, 0] == cand[w, 0] and \
                    normals[r, c, 1] == cand[w, 1] and normals[r, c, 2] == cand[w, 2]:
                votes[w, 1] += 1
    spikes = 0
    for e in range(k):
        if not same[e] and votes[e, 0] > 0 and 2 * votes[e, 1] > cnt[e]:
            spikes += 1
        else:
            votes[e, 1] = -1   # not a point mass
    if spikes == 0 or spikes == k:
        return
    for r in range(blk.y0, blk.y1):
        for c in range(blk.x0, blk.x1):
            w = win[(r - blk.y0) * bw + c - blk.x0]
            if votes[w, 1] < 0:
                continue
            vx, vy, vz = normals[r, c, 0], normals[r, c, 1], normals[r, c, 2]
            if vx == cand[w, 0] and vy == cand[w, 1] and vz == cand[w, 2]:
                continue
            # The closest group that is not a point mass (lowest index on ties).
            best = -np.inf
            to = -1
            for e in range(k):
                d = ex[e, 0] * vx + ex[e, 1] * vy + ex[e, 2] * vz
                if votes[e, 1] < 0 and d > best:
                    best = d
                    to = e
            if cnt[to] == 0:
                fv[to, 0], fv[to, 1], fv[to, 2] = vx, vy, vz
            elif same[to] and (fv[to, 0] != vx or fv[to, 1] != vy or fv[to, 2] != vz):
                same[to] = False
            cnt[to] += 1
            _accumulate(sums, mom, to, vx, vy, vz, 1.0)
    for e in range(k):
        if votes[e, 1] >= 0:   # a point mass: its majority vector, exactly
            cnt[e] = votes[e, 1]
            same[e] = True
            fv[e, 0], fv[e, 1], fv[e, 2] = cand[e, 0], cand[e, 1], cand[e, 2]


@njit(cache=True, inline="always")
def _group_direction(ex, sums, fv, same, e, members):
    """Direction and spread Q of group ``e``: the first member when all are one vector (Q = 0),
    else the normalised mean (the exemplar if the mean vanishes)."""
    if same[e]:
        return fv[e, 0], fv[e, 1], fv[e, 2], 0.0
    sx = sums[e, 0]
    sy = sums[e, 1]
    sz = sums[e, 2]
    s = np.sqrt(sx * sx + sy * sy + sz * sz)
    if s > 1e-12 * members:
        dx = sx / s
        dy = sy / s
        dz = sz / s
    else:
        dx = ex[e, 0]
        dy = ex[e, 1]
        dz = ex[e, 2]
    q = 1.0 - s / members
    return dx, dy, dz, min(1.0, max(0.0, q))


@njit(cache=True, inline="always")
def _group_covariance(mom, e, members, dx, dy, dz):
    """Tangent-plane covariance of group ``e`` about d, in d's frame: t^T M t, t^T M b,
    b^T M b with M the members' mean n n^T (their mean is along d, so these are central
    moments)."""
    tx, ty, tz, bx, by, bz = frame(dx, dy, dz)
    inv = 1.0 / members
    m0, m1, m2 = mom[e, 0] * inv, mom[e, 1] * inv, mom[e, 2] * inv
    m3, m4, m5 = mom[e, 3] * inv, mom[e, 4] * inv, mom[e, 5] * inv
    mtx = m0 * tx + m1 * ty + m2 * tz
    mty = m1 * tx + m3 * ty + m4 * tz
    mtz = m2 * tx + m4 * ty + m5 * tz
    mbx = m0 * bx + m1 * by + m2 * bz
    mby = m1 * bx + m3 * by + m4 * bz
    mbz = m2 * bx + m4 * by + m5 * bz
    return (max(0.0, tx * mtx + ty * mty + tz * mtz), tx * mbx + ty * mby + tz * mbz,
            max(0.0, bx * mbx + by * mby + bz * mbz))


@njit(cache=True, inline="always")
def _heaviest_unused(used, cnt, k):
    """The unused group with the most members (lowest index on ties): ``(e, members)``, e = -1 if none."""
    be = -1
    bc = 0
    for e in range(k):
        if not used[e] and cnt[e] > bc:
            bc = cnt[e]
            be = e
    return be, bc


@njit(cache=True, inline="always")
def _write_groups(sc, k, n, out):
    """Step 5b: the groups (scratch ``sc``) into the texel's slots ``out`` by decreasing
    weight; unused slots cleared. Once per texel, so the NamedTuples stay whole here."""
    ex, cnt, sums, mom, fv, used, same = sc.ex, sc.cnt, sc.sums, sc.mom, sc.fv, sc.used, sc.same
    odir, ow, oq, oc = out.direction, out.weight, out.spread, out.covariance
    slot = 0
    for _s in range(k):
        be, bc = _heaviest_unused(used, cnt, k)
        if be < 0:
            break
        used[be] = True
        dx, dy, dz, q = _group_direction(ex, sums, fv, same, be, bc)
        c0 = c1 = c2 = 0.0
        if q > 0.0:
            c0, c1, c2 = _group_covariance(mom, be, bc, dx, dy, dz)
        oc[slot, 0] = c0
        oc[slot, 1] = c1
        oc[slot, 2] = c2
        odir[slot, 0] = dx
        odir[slot, 1] = dy
        odir[slot, 2] = dz
        ow[slot] = bc / n
        oq[slot] = q
        slot += 1
    for s2 in range(slot, ow.shape[0]):
        odir[s2, 0] = 0.0
        odir[s2, 1] = 0.0
        odir[s2, 2] = 1.0
        ow[s2] = 0.0
        oq[s2] = 0.0
        oc[s2, 0] = 0.0
        oc[s2, 1] = 0.0
        oc[s2, 2] = 0.0


@njit(cache=True, inline="always")
def _texel(normals, blk, prm, sc, out):
    """Learn and group one texel's block (module docstring, steps 2-5) into its slots
    ``out`` (a `_Groups` of one texel); return the cycles run (negative when the cycle cap
    stopped it). ``sc.state`` must hold the texel's seeded stream.

    The scratch arrays leave their NamedTuple here, and each step gets the ones it uses:
    an inline step handed the whole `_Scratch` reference-counts all 15 arrays per call
    (SBM learning ran about 1.1x slower that way). Inlined into the texel loop of
    `_level_kernel`: as a call it cost 9 % more (CPU, one thread, 1024² map).
    """
    perm, sv, order, memb, ex, cnt = sc.perm, sc.sv, sc.order, sc.memb, sc.ex, sc.cnt
    rates, state = sc.rates, sc.state
    n = (blk.y1 - blk.y0) * (blk.x1 - blk.x0)
    ns = min(n, prm.max_samples)
    k = _seed_exemplars(normals, blk, n, ns, prm.k, perm, ex, state)
    cycles = 0
    if k >= 2:
        # Steps 3-4: competitive learning of the k exemplars on the learning set.
        _learning_set(normals, blk, ns, perm, sv, memb)
        _spread_exemplars(sv, ns, ex, k, sc.near)
        alpha = prm.alpha
        prev_err = np.inf
        done = False
        for _cycle in range(prm.max_cycles):
            cycles += 1
            _shuffle(order, ns, state)
            _visit(order, sv, ex, cnt, rates, k, ns, alpha, prm.neighbourhood)
            k, nrep = _replace_dead(ex, sv, cnt, k, ns)
            changed, err, empty = _assign(ex, sv, cnt, memb, k, ns, sc.chunk, sc.cwin)
            if changed <= _SETTLED * ns and nrep == 0 and not empty:
                done = True
                break
            err /= ns
            if not err < prev_err * (1.0 - _STALL):
                alpha *= prm.decay
            prev_err = err
        if not done:
            cycles = -cycles
    _gather_groups(normals, blk, k, ex, sc)
    if prm.point_masses and k >= 2:
        _point_masses(normals, blk, k, ex, sc)
    _write_groups(sc, k, n, out)
    return cycles


@njit(cache=True, inline="always")
def _largest_gap(bounds):
    """Largest ``bounds[i + 1] - bounds[i]``: the longest block side."""
    m = 0
    for i in range(bounds.shape[0] - 1):
        m = max(m, bounds[i + 1] - bounds[i])
    return m


@njit(cache=True, parallel=True)
def _level_kernel(normals, row_b, col_b, prm, odir, ow, oq, oc, out_cycles):
    """Every texel of a level: blocks ``row_b`` x ``col_b`` (block_bounds), parameters
    ``prm`` (`_Learning`), groups into ``odir, ow, oq, oc`` (the arrays of a level's
    `_Groups`: loose, because a ``parallel=True`` kernel must not write into arrays it
    took out of a NamedTuple, docs/choices.md "Kernel arguments"), cycles into
    ``out_cycles`` (H_L, W_L)."""
    hl = row_b.shape[0] - 1
    wl = col_b.shape[0] - 1
    ntex = hl * wl
    nmax = _largest_gap(row_b) * _largest_gap(col_b)
    smax = min(nmax, prm.max_samples)
    # Fixed chunks, each with its own scratch; a texel's result depends only on its own
    # seeded stream, so the chunking and thread count cannot change the output.
    nchunks = min(ntex, 1024)
    seed_mix = mix64(prm.seed)
    level_mix = mix64(np.uint64(prm.level) ^ seed_mix)
    for ch in prange(nchunks):
        t0 = ch * ntex // nchunks
        t1 = (ch + 1) * ntex // nchunks
        sc = _new_scratch(nmax, smax, prm.k)
        for t in range(t0, t1):
            ty = t // wl
            tx = t - ty * wl
            sc.state[0] = mix64(level_mix + mix64(np.uint64(t)))
            blk = _Block(row_b[ty], row_b[ty + 1], col_b[tx], col_b[tx + 1])
            texel_out = _Groups(odir[ty, tx], ow[ty, tx], oq[ty, tx], oc[ty, tx])
            out_cycles[ty, tx] = _texel(normals, blk, prm, sc, texel_out)


# --------------------------------------------------------------------------- python API


# long: one keyword per field of SBMParams that shapes a level, plus point_masses and size.
def sbm_level(normals: np.ndarray, level: int, k: int, *, seed: int = 0,
              max_cycles: int = DEFAULT_MAX_CYCLES, max_samples: int = DEFAULT_MAX_SAMPLES,
              alpha: float = 0.25, alpha_decay: float = 0.5, neighbourhood: float = DEFAULT_NEIGHBOURHOOD,
              point_masses: bool = False, size: tuple[int, int] | None = None) -> tuple[SBMLevel, np.ndarray]:
    """Learn the exemplar groups of one level (L >= 1) of a unit-normal map.

    The keyword options are the fields of :class:`~fourtex.core.params.SBMParams` that
    shape one level (hence more than ten parameters), plus:

    Parameters
    ----------
    normals : ndarray, shape (H, W, 3), float64
        Unit level-0 normals (see `fourtex.bump.normals.clean_normals`).
    level : int
        L >= 1; the level size is ``max(1, W >> L) x max(1, H >> L)`` unless `size` is given.
    k : int
        Requested exemplars per texel (1..MAX_VECTORS). The slot count is ``min(k, largest
        block)``; each texel uses at most its block's distinct vectors.
    point_masses : bool
        Keep a group's majority of identical vectors apart (module docstring, step 5;
        what continuous learning does).
    size : (W_L, H_L), optional
        Override the level size (any 1 <= W_L <= W, 1 <= H_L <= H), e.g. one block for
        the whole map.

    Returns
    -------
    level : SBMLevel
    cycles : ndarray, shape (H_L, W_L), int64
        Learning cycles per texel, negative where ``max_cycles`` stopped learning.
    """
    normals = np.ascontiguousarray(normals, dtype=np.float64)
    if normals.ndim != 3 or normals.shape[2] != 3 or normals.shape[0] < 1 or normals.shape[1] < 1:
        raise ValueError(f"normals must have shape (H, W, 3), got {normals.shape}")
    if level < 1:
        raise ValueError(f"level must be >= 1 (level 0 is the input), got {level}")
    if k == "auto":
        raise ValueError("sbm_level needs an integer k (use SBMParams.k_for_level for 'auto')")
    p = SBMParams(vectors=k, seed=seed, max_cycles=max_cycles, max_samples=max_samples, alpha=alpha,
                  alpha_decay=alpha_decay, neighbourhood=neighbourhood)
    k, seed, max_cycles, max_samples = p.vectors, p.seed, p.max_cycles, p.max_samples
    h, w = normals.shape[:2]
    wl, hl = size if size is not None else (max(1, w >> level), max(1, h >> level))
    row_b, col_b = block_bounds(h, hl), block_bounds(w, wl)
    biggest = int(np.max(np.diff(row_b)) * np.max(np.diff(col_b)))
    slots = min(k, biggest)
    out = _Groups(np.empty((hl, wl, slots, 3), np.float32), np.empty((hl, wl, slots), np.float32),
                  np.empty((hl, wl, slots), np.float32), np.empty((hl, wl, slots, 3), np.float32))
    cycles = np.empty((hl, wl), np.int64)
    prm = _Learning(slots, np.uint64(seed), level, int(max_cycles), int(max_samples), float(alpha),
                    float(alpha_decay), float(neighbourhood), bool(point_masses))
    _level_kernel(normals, row_b, col_b, prm, *out, cycles)
    return SBMLevel(level, *out), cycles


def learn_block(vectors, k: int, *, seed: int = 0, level: int = 1, **options):
    """Exemplar groups of one block of vectors (the per-texel step of `sbm_level`).

    Parameters
    ----------
    vectors : array_like, shape (N, 3)
        Unit vectors (zero / non-finite ones are replaced by (0, 0, 1) first).
    k : int
    seed, level : int
        Seed the texel's generator as texel 0 of `level` would be.
    **options
        ``max_cycles``, ``max_samples``, ``alpha``, ``alpha_decay``, ``neighbourhood``.

    Returns
    -------
    direction : ndarray, shape (min(k, N), 3), float32
    weight, spread : ndarray, shape (min(k, N),), float32
    cycles : int
        Negative when the cycle cap stopped learning.
    """
    v = clean_normals(np.asarray(vectors, dtype=np.float64).reshape(-1, 3)).normals
    if v.shape[0] < 1:
        raise ValueError("need at least one vector")
    lv, cycles = sbm_level(v[None], level, k, seed=seed, size=(1, 1), **options)
    return lv.direction[0, 0], lv.weight[0, 0], lv.spread[0, 0], int(cycles[0, 0])


def sbm_pyramid(normals, *, params: SBMParams | None = None, progress=None, **overrides) -> SBMResult:
    """The full Super Bump Mapping pyramid of a normal map.

    Parameters
    ----------
    normals : array_like, shape (H, W, 3)
        Level-0 normals (any length; zero / non-finite ones are replaced by (0, 0, 1) and
        counted in ``n_replaced``).
    params : SBMParams, optional
        Learning parameters (default: the defaults).
    **overrides
        Individual :class:`~fourtex.core.params.SBMParams` fields over ``params``:
        ``vectors`` ("auto": ``k_L = L + 1``, thesis table 29; an int fixes k for every
        level >= 1), ``seed``, ``max_cycles``, ``max_samples`` (>= MAX_VECTORS),
        ``alpha``, ``alpha_decay``, ``neighbourhood``, ``learn_from`` ("continuous":
        levels >= 1 learn from the bilinear field on ``learn_subsamples^2`` sub-cells per
        texel, :mod:`fourtex.bump.continuous`; "texels": from the texel centres).
    progress : callable, optional
        Called as ``progress(level, n_levels)`` after each level.

    Returns
    -------
    SBMResult
    """
    p = params if params is not None else SBMParams()
    if overrides:
        p = SBMParams.from_dict(p.to_dict(), **overrides)
    arr = np.asarray(normals, dtype=np.float64)
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ValueError(f"normals must have shape (H, W, 3), got {arr.shape}")
    clean = clean_normals(arr)
    n = clean.normals
    h, w = n.shape[:2]
    sizes = level_sizes(w, h)
    t0 = time.perf_counter()
    lv0 = SBMLevel(0, n.astype(np.float32)[:, :, None, :], np.ones((h, w, 1), np.float32),
                   np.zeros((h, w, 1), np.float32), np.zeros((h, w, 1, 3), np.float32))
    levels = [lv0]
    stats = [{"level": 0, "width": w, "height": h, "k": 1, "seconds": time.perf_counter() - t0,
              "cycles_mean": 0.0, "cycles_max": 0, "capped": 0}]
    if progress is not None:
        progress(0, len(sizes))
    # The vectors each level's blocks learn from: the continuous field or the texels.
    learn = bilinear_field(n, field_subsamples(w, h, p.subsamples))
    for level in range(1, len(sizes)):
        t0 = time.perf_counter()
        lv, cycles = sbm_level(learn, level, p.k_for_level(level), seed=p.seed, max_cycles=p.max_cycles,
                               max_samples=p.max_samples, alpha=p.alpha, alpha_decay=p.alpha_decay,
                               neighbourhood=p.neighbourhood, point_masses=p.learn_from == "continuous",
                               size=sizes[level])
        levels.append(lv)
        ac = np.abs(cycles)
        stats.append({"level": level, "width": lv.width, "height": lv.height, "k": lv.k,
                      "seconds": time.perf_counter() - t0, "cycles_mean": float(ac.mean()),
                      "cycles_max": int(ac.max()), "capped": int(np.count_nonzero(cycles < 0))})
        if progress is not None:
            progress(level, len(sizes))
    return SBMResult(levels, p, stats, clean.n_replaced)


# --------------------------------------------------------------------------- shading helpers

def _mean_length(r) -> np.ndarray:
    r = np.asarray(r, dtype=np.float64)
    if not np.all(np.isfinite(r)) or np.any(r < -1e-6) or np.any(r > 1.0 + 1e-6):
        raise ValueError("mean length r must be finite and in [0, 1] (r = 1 - spread)")
    return np.clip(r, 0.0, 1.0)


def toksvig_factor(r, s) -> np.ndarray:
    """Toksvig's factor ``f = r / (r + s (1 - r))`` for mean length ``r = 1 - Q`` and Phong exponent ``s``.

    Returns 1 at r = 1 (a sharp group keeps its exponent) and 0 at r = 0; with s = 0 it is 1
    (an exponent of 0 stays 0 anyway). Broadcasts over r and s.
    """
    r = _mean_length(r)
    s = np.asarray(s, dtype=np.float64)
    if not np.all(np.isfinite(s)) or np.any(s < 0):
        raise ValueError("Phong exponent s must be finite and >= 0")
    den = r + s * (1.0 - r)
    return np.where(den > 0, r / np.where(den > 0, den, 1.0), 1.0)


def toksvig_exponent(r, s) -> np.ndarray:
    """The Phong exponent a group of mean length ``r = 1 - Q`` shows: ``f s = r s / (r + s (1 - r))``.

    Bounded by ``s`` and by ``r / (1 - r)``; finite for every r in [0, 1] and s >= 0.
    """
    return toksvig_factor(r, s) * np.asarray(s, dtype=np.float64)


def vmf_kappa(r) -> np.ndarray:
    """von Mises-Fisher concentration estimate ``kappa = (3 r - r^3) / (1 - r^2)`` (Banerjee et al.).

    ``1 - r^2`` is evaluated as ``(1 - r)(1 + r)`` with ``1 - r`` floored at
    `KAPPA_MIN_ONE_MINUS_R`, so r -> 1 gives a large finite kappa (~1.5e12) instead of inf,
    and r -> 0 gives kappa ~ 3 r -> 0.
    """
    r = _mean_length(r)
    one_minus = np.maximum(1.0 - r, KAPPA_MIN_ONE_MINUS_R)
    return (3.0 * r - r ** 3) / (one_minus * (1.0 + r))


# --------------------------------------------------------------------------- file job


