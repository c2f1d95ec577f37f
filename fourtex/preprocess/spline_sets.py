"""The spline scheme's frequency sets (docs/spline.md §3).

Residual-ranked, one bin per footprint class, sized to a memory budget.

A pixel reads the base of :func:`fourtex.preprocess.spline.probe_config` -- levels
``L0, L1`` blended by ``f``, ``count`` probes along its major axis -- whose response to
frequency ``k`` is ``Rb(k) Q(p_k)``, ``Rb = (1 - f) R_L0 + f R_L1`` and ``Q`` the probes'
(docs/spline.md §2). Its one bin ``(a, L0, E)`` (angle sector, base level, elongation
class) adds the stored terms weighted by ``S_k(J) - Rb(k) Q(p_k)``, so a candidate is
worth what it leaves out: its **score** in bin ``b`` is

    amp_k^2 * mean_q (S_k(J_q) - Rb_q(k) Q_q(p_k))^2

over the bin's 8 sample footprints ``J_q`` (2 angles across the sector x 2 base LODs
across the level x 2 elongations across the class). Every canonical frequency is a
candidate, inside the band and out. Each bin keeps its best ``terms``; then one global
threshold keeps the best entries of all bins that fit the memory ``budget``.

Selection is exact (the top of the full ranking, tested against brute force) without
scoring every candidate in every bin: candidates are grouped in polar cells of the
frequency half-plane (32 rings of ``|omega|`` x 16 angle sectors), by descending
amplitude inside a cell, and a bin merges the cells by the bound ``amp^2 beta_b(cell)``,
``beta_b = max(S_max, G_max)^2`` (the squared residual is at most the larger of the
footprint's attenuation, bounded over the cell with the bin's shortest axes and its
angles, and the base's, bounded by the levels' Gaussian at the cell's inner radius); it
stops when the best bound left is below its worst kept score.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from fourtex._kernels.fastmath import exp_neg, sincos
from fourtex._kernels.heap import better, max_sift_down, max_sift_up, sift_down, sift_up
from fourtex.core.levels import level_sizes
from fourtex.formats.gpu_layout import texels_per_frequency
from fourtex.formats.spline_layout import SplineBase, SplineSets, row_layout, spline_bins
from fourtex.preprocess.spline import (
    inverse_lod_map,
    level_variances,
    probe_config,
    response_tables,
)

__all__ = ["bin_samples", "class_samples", "spline_sets", "budget_entries", "score_all", "SAMPLES", "SCORE_FLOOR"]

#: Sample footprints per bin: 2 angles x 2 base LODs x 2 elongations at the Gauss-Legendre
#: nodes of each interval (27, three of each at the thirds' midpoints, ranked 1-4% better
#: on the slope and stripes at 256² and cost 3.4x the time).
SAMPLES = 8
#: Offsets of the samples inside a bin: fractions of the level's LOD octave and of the
#: elongation octave (the 2-point Gauss-Legendre nodes, 1/2 -+ 1/(2 sqrt 3)).
_NODES = (0.5 - 0.5 / math.sqrt(3.0), 0.5 + 0.5 / math.sqrt(3.0))
#: Elongations sampled in the last (open) class, in octaves above its lower bound.
_LAST_CLASS = (0.7, 2.5)
#: Angle offsets in sector widths.
_ANGLES = (-0.5 / math.sqrt(3.0), 0.5 / math.sqrt(3.0))
#: Candidates of a cell sorted by amplitude before the selection; a bin that reads past a
#: cell's sorted part sorts twice as many more (the kept entries of a 1024² photograph-like
#: texture sit at depth 3 / 20 / 67 of their cells at the 50th / 90th / 99th percentile, so
#: sorting every cell to its full read limit of 1024 sorted 20x what is read).
_FIRST_SORTED = 32
#: A bin scores at most this many times its ``terms`` candidates, in the order of their bound
#: (measured on the slope at 256² and 512² and the stripes at 256²: 16x and 8x give the same
#: error to 4 digits as no limit, 4x changes it by 0.4%).
EVAL_FACTOR = 8
#: ... and never fewer than this many (a small ``terms`` still gets an exact ranking).
MIN_EVALS = 1024
#: Scores below this fraction of the largest squared amplitude are not stored: such a term
#: changes no pixel by more than 1e-10 of the strongest frequency's amplitude (well below
#: float32 rounding), and without a floor a bin whose candidates all score 0 in float64
#: (the top levels) would scan every candidate.
SCORE_FLOOR = 1e-20
#: Cells of the frequency half-plane the selection merges: rings of |omega| times sectors of
#: its angle (more: tighter bounds, more bookkeeping).
_RINGS = 32
_SECTORS = 16


class _Samples:
    """The sample footprints of every bin and the base each reads (arrays (B, SAMPLES), coef (B, SAMPLES, P))."""

    def __init__(self, nb, probes):
        z = lambda *s: np.zeros((nb, SAMPLES) + s)  # noqa: E731
        self.c, self.s, self.a1, self.a2, self.f = z(), z(), z(), z(), z()
        self.count = np.zeros((nb, SAMPLES), np.int64)
        self.half_spacing = z()
        self.coef = z(probes)
        self.l2min = np.zeros(nb)
        self.l1min = np.zeros(nb)
        self.theta = np.zeros((nb, 2))


# long: a numba step takes plain arrays, not a NamedTuple (docs/choices.md "Kernel arguments")
def _fill_bin(smp, r, a, L, E, n_levels, angles, base, var, coef, weights):
    """Row ``r`` of ``smp``: the 8 sample footprints of bin ``(a, L, E)`` and the base each reads."""
    q = 0
    fes = _NODES if E < base.elongations - 1 else _LAST_CLASS
    for dth in _ANGLES:
        th = math.pi * (a + dth) / angles
        c, s = math.cos(th), math.sin(th)
        for fl in _NODES:
            l2w = inverse_lod_map(L + fl, base.lod_shift)
            for fe in fes:
                rho = 2.0 ** (E + fe)
                if rho <= base.anisotropy:
                    l1, l2 = rho * l2w, l2w
                else:
                    l1 = base.anisotropy * l2w
                    l2 = l1 / rho
                L0, L1, f, count, spacing = probe_config(l1, l2, c, s, base.lod_shift, var, base.anisotropy,
                                                         base.probes, coef, weights)
                if L0 != L:
                    raise AssertionError(f"sample of bin {(a, L, E)} reads level {L0}")
                smp.c[r, q], smp.s[r, q] = c, s
                smp.a1[r, q], smp.a2[r, q] = 0.5 * l1, 0.5 * l2
                smp.f[r, q] = f
                smp.count[r, q] = count
                smp.half_spacing[r, q] = 0.5 * spacing
                smp.coef[r, q] = coef
                q += 1
    smp.l2min[r] = smp.a2[r].min()
    smp.l1min[r] = smp.a1[r].min()
    th = np.arctan2(smp.s[r], smp.c[r])
    smp.theta[r] = th.min(), th.max()


def bin_samples(width: int, height: int, angles: int, base: SplineBase) -> _Samples:
    """The 8 sample footprints of every bin and their bases (docs/spline.md §3).

    Sample ``(i, j, m)`` of bin ``(a, L, E)``: major-axis angle ``(a + {-g, g}[i]) 180 / A``
    degrees, ``g = 1 / (2 sqrt 3)``; base LOD ``L + {1/2 - g, 1/2 + g}[j]`` (the widened
    minor axis ``l2w = inverse_lod_map(lod)``); elongation ``rho = 2^(E + {1/2 - g, 1/2 + g}[m])``
    (last class: ``2^(E + {0.7, 2.5})``); axes ``l1 = rho l2w, l2 = l2w`` when
    ``rho <= anisotropy``, else ``l1 = anisotropy l2w, l2 = l1 / rho``.
    """
    n_levels = len(level_sizes(width, height))
    bins = spline_bins(n_levels, angles, base.elongations)
    var = level_variances(width, height, base.gammas)
    smp = _Samples(len(bins), base.probes)
    coef = np.zeros(base.probes)
    weights = np.zeros(base.probes)
    for r, (a, L, E) in enumerate(bins):
        _fill_bin(smp, r, a, L, E, n_levels, angles, base, var, coef, weights)
    return smp


def class_samples(width: int, height: int, angles: int, base: SplineBase, level: int, elongation: int) -> list:
    """Bin ``(0, level, elongation)``'s samples as the arrays ``_residual2`` reads.

    ``c, s, a1, a2, f, half_spacing, coef``.
    """
    n_levels = len(level_sizes(width, height))
    smp = _Samples(1, base.probes)
    _fill_bin(smp, 0, 0, level, elongation, n_levels, angles, base, level_variances(width, height, base.gammas),
              np.zeros(base.probes), np.zeros(base.probes))
    return [smp.c[0], smp.s[0], smp.a1[0], smp.a2[0], smp.f[0], smp.half_spacing[0], np.ascontiguousarray(smp.coef[0])]


# long: a numba step takes plain arrays, not a NamedTuple (docs/choices.md "Kernel arguments")
@numba.njit(cache=True, error_model="numpy")
def _residual2(ox, oy, r0, r1, c, s, a1, a2, f, half_spacing, coef):
    """``mean_q (S_q - ((1 - f_q) r0 + f_q r1) Q_q)^2`` of one frequency over one bin's samples.

    Branch-free over the samples, so the loop vectorises: a sample with one probe has
    ``half_spacing = 0`` and ``coef = (1, 0, ...)``, whose Chebyshev sum is 1.
    """
    acc = 0.0
    nq = c.shape[0]
    P = coef.shape[1]
    for q in range(nq):
        p = c[q] * ox + s[q] * oy
        qq = -s[q] * ox + c[q] * oy
        sk = exp_neg(-0.5 * (a1[q] * a1[q] * p * p + a2[q] * a2[q] * qq * qq))
        _, cx = sincos(half_spacing[q] * p)
        t_prev = 1.0
        t_cur = cx
        qr = coef[q, 0] + coef[q, 1] * cx if P > 1 else coef[q, 0]
        for m in range(2, P):
            t_next = 2.0 * cx * t_cur - t_prev
            qr += coef[q, m] * t_next
            t_prev = t_cur
            t_cur = t_next
        res = sk - ((1.0 - f[q]) * r0 + f[q] * r1) * qr
        acc += res * res
    return acc / nq


#: Candidates a bin scores together (their loops over a sample vectorise).
_BATCH = 16


# long: a numba step takes plain arrays, not a NamedTuple (docs/choices.md "Kernel arguments")
@numba.njit(cache=True, error_model="numpy")
def _residual2_batch(ox, oy, r0, r1, n, c, s, a1, a2, f, half_spacing, coef, buf, out):
    """:func:`_residual2` of ``n`` frequencies at once (arrays of ``_BATCH``), into ``out``.

    A step run per batch of candidates: it takes the arrays it reads one by one
    (docs/choices.md, "Kernel arguments: NamedTuples at the entry, plain arrays in the steps (issue 8)"),
    hence its 14 arguments.

    The same arithmetic in the same order per frequency (so the same bits), one sample at
    a time over the batch: each inner loop runs over the frequencies and vectorises.
    """
    P = coef.shape[1]
    nq = c.shape[0]
    sk, cx, t0, t1, qr = buf[0], buf[1], buf[2], buf[3], buf[4]
    for i in range(n):
        out[i] = 0.0
    for q in range(nq):
        cq, sq, a1q, a2q, fq, hq = c[q], s[q], a1[q], a2[q], f[q], half_spacing[q]
        for i in range(n):
            p = cq * ox[i] + sq * oy[i]
            pp = -sq * ox[i] + cq * oy[i]
            sk[i] = exp_neg(-0.5 * (a1q * a1q * p * p + a2q * a2q * pp * pp))
            _, x = sincos(hq * p)
            cx[i] = x
            t0[i] = 1.0
            t1[i] = x
            qr[i] = coef[q, 0] + coef[q, 1] * x if P > 1 else coef[q, 0]
        for m in range(2, P):
            cm = coef[q, m]
            for i in range(n):
                tn = 2.0 * cx[i] * t1[i] - t0[i]
                qr[i] += cm * tn
                t0[i] = t1[i]
                t1[i] = tn
        for i in range(n):
            res = sk[i] - ((1.0 - fq) * r0[i] + fq * r1[i]) * qr[i]
            out[i] += res * res
    for i in range(n):
        out[i] /= nq


class _Cand(NamedTuple):
    """The live candidates in cell order: frequencies, ``omega``, ``amp^2``, ``k mod W`` and ``k mod H``."""

    kx: np.ndarray
    ky: np.ndarray
    ox: np.ndarray
    oy: np.ndarray
    amp2: np.ndarray
    cx: np.ndarray
    cy: np.ndarray


class _Cells(NamedTuple):
    """Polar cells: ``start`` (K + 1,) offsets into the candidates, ``rho`` (K,) inner radii, ``phi`` (K, 2) angles.

    ``sorted_end`` (K,): each cell is sorted by descending ``amp2`` up to there, and
    ``order`` (M,) maps a position back to its candidate; the selection extends a cell's
    sorted prefix (and permutes ``order`` with it) when a bin reads that far.
    """

    start: np.ndarray
    rho: np.ndarray
    phi: np.ndarray
    sorted_end: np.ndarray
    order: np.ndarray


class _Tables(NamedTuple):
    """Per-level response tables ``rx`` (n_levels, W), ``ry`` (n_levels, H) and the smaller prefilter variance."""

    rx: np.ndarray
    ry: np.ndarray
    min_var: np.ndarray


class _Bins(NamedTuple):
    """Per bin (B rows): its level, its samples' arrays (B, SAMPLES[, P]), the bound's extremes and its floor."""

    level: np.ndarray
    c: np.ndarray
    s: np.ndarray
    a1: np.ndarray
    a2: np.ndarray
    f: np.ndarray
    half_spacing: np.ndarray
    coef: np.ndarray
    a1min: np.ndarray
    a2min: np.ndarray
    theta: np.ndarray
    floor: np.ndarray


class _Run(NamedTuple):
    """Scalars of the selection: levels, entries kept per bin, most candidates scored per bin."""

    n_levels: int
    cap: int
    max_evals: int


@numba.njit(cache=True, inline="always")
def _min_abs_trig(lo, hi, sine):
    """``min |cos x|`` (``sine``: ``min |sin x|``) over ``x in [lo, hi]``, ``hi - lo < pi``."""
    shift = 0.0 if sine else 0.5 * math.pi
    # a zero of the function inside the interval: k pi + shift in [lo, hi]
    k = math.ceil((lo - shift) / math.pi)
    if k * math.pi + shift <= hi:
        return 0.0
    if sine:
        return min(abs(math.sin(lo)), abs(math.sin(hi)))
    return min(abs(math.cos(lo)), abs(math.cos(hi)))


@numba.njit(cache=True)
def _cell_bounds(cell_rho, cell_phi, theta, a1min, a2min, vmin, beta):
    """``beta[cell] >= (S - Rb Q)^2`` for every frequency of the cell and every sample of the bin.

    ``S <= exp(-(a1min^2 p_min^2 + a2min^2 q_min^2) / 2)`` with ``p``, ``q`` the frequency's
    components along and across the major axis, minimised over the cell (inner radius,
    angle interval) and the samples' angles ``theta``; ``0 <= Rb Q <= Rb <= G(|omega|)``
    with the smaller prefilter variance ``vmin`` of the two levels (``T <= 1``, ``|Q| <= 1``).
    """
    for cell in range(cell_rho.shape[0]):
        rho = cell_rho[cell]
        lo = cell_phi[cell, 0] - theta[1]
        hi = cell_phi[cell, 1] - theta[0]
        pmin = rho * _min_abs_trig(lo, hi, False)
        qmin = rho * _min_abs_trig(lo, hi, True)
        s_hi = math.exp(-0.5 * (a1min * a1min * pmin * pmin + a2min * a2min * qmin * qmin))
        g_hi = math.exp(-0.5 * vmin * rho * rho)
        bound = max(s_hi, g_hi)
        beta[cell] = min(1.0, bound * bound)


# long: one pass over the cells owning its heap buffers; steps with array arguments cost reference
# counting per call (docs/choices.md "Kernel arguments")
@numba.njit(cache=True)
def _select(cand, cells, tables, bins, run):
    """Top-``run.cap`` candidates of every bin by score, best first (module docstring).

    ``cand`` (:class:`_Cand`) in cell order, ``cells`` (:class:`_Cells`) their offsets,
    inner radii and angle intervals, descending ``amp2`` inside a cell. A bin merges the
    cells by the bound ``amp2 * beta`` (a max-heap of cells) and stops when the best bound
    left is below its worst kept score, or after ``run.max_evals`` scores. Returns ``out``
    (B, cap) candidate indices, ``scores`` (B, cap), ``counts`` (B,) and ``evals`` (B,),
    the candidates scored.
    """
    kx, ky, ox, oy, amp2, cand_x, cand_y = cand.kx, cand.ky, cand.ox, cand.oy, cand.amp2, cand.cx, cand.cy
    cell_start, cell_rho, cell_phi = cells.start, cells.rho, cells.phi
    rx, ry, min_var = tables.rx, tables.ry, tables.min_var
    bin_level, smp_c, smp_s, a1, a2, f = bins.level, bins.c, bins.s, bins.a1, bins.a2, bins.f
    half_spacing, coef, a1min, a2min, theta, floors = (bins.half_spacing, bins.coef, bins.a1min, bins.a2min,
                                                       bins.theta, bins.floor)
    n_levels, cap, max_evals = run.n_levels, run.cap, run.max_evals
    nb = bin_level.shape[0]
    nc = cell_rho.shape[0]
    out = np.zeros((nb, cap), np.int64)
    scores = np.zeros((nb, cap))
    counts = np.zeros(nb, np.int64)
    evals = np.zeros(nb, np.int64)
    ksq = kx * kx + ky * ky
    heap_i = np.empty(cap, np.int64)
    heap_s = np.empty(cap)
    ptr = np.empty(nc, np.int64)
    beta = np.empty(nc)
    rkey = np.empty(nc)  # max-heap of cells by bound
    ridx = np.empty(nc, np.int64)
    bidx = np.empty(_BATCH, np.int64)
    box = np.empty(_BATCH)
    boy = np.empty(_BATCH)
    br0 = np.empty(_BATCH)
    br1 = np.empty(_BATCH)
    bres = np.empty(_BATCH)
    buf = np.empty((5, _BATCH))
    for b in range(nb):
        L = bin_level[b]
        L1 = min(L + 1, n_levels - 1)
        floor = floors[b]
        _cell_bounds(cell_rho, cell_phi, theta[b], a1min[b], a2min[b], min(min_var[L], min_var[L1]), beta)
        nh = 0
        for r in range(nc):
            ptr[r] = cell_start[r]
            if ptr[r] < cell_start[r + 1]:
                ridx[nh] = r
                rkey[nh] = amp2[ptr[r]] * beta[r]
                max_sift_up(rkey, ridx, nh)
                nh += 1
        size = 0
        while nh > 0 and evals[b] < max_evals:
            if rkey[0] < floor or (size == cap and rkey[0] < heap_s[0]):
                break
            # Pop a batch in bound order (the first is the one the test above admitted).
            nb_ = 0
            while nh > 0 and nb_ < _BATCH and evals[b] + nb_ < max_evals:
                if nb_ > 0 and (rkey[0] < floor or (size == cap and rkey[0] < heap_s[0])):
                    break
                r = ridx[0]
                i = ptr[r]
                ptr[r] += 1
                bidx[nb_] = i
                nb_ += 1
                # Re-key the root cell (or drop it) and sift it down.
                if ptr[r] < cell_start[r + 1]:
                    if ptr[r] == cells.sorted_end[r]:
                        _extend(cand, cells, ksq, r)
                    rkey[0] = amp2[ptr[r]] * beta[r]
                else:
                    nh -= 1
                    rkey[0] = rkey[nh]
                    ridx[0] = ridx[nh]
                max_sift_down(rkey, ridx, nh)
            for k in range(nb_):
                i = bidx[k]
                box[k] = ox[i]
                boy[k] = oy[i]
                br0[k] = rx[L, cand_x[i]] * ry[L, cand_y[i]]
                br1[k] = rx[L1, cand_x[i]] * ry[L1, cand_y[i]]
            _residual2_batch(box, boy, br0, br1, nb_, smp_c[b], smp_s[b], a1[b], a2[b], f[b], half_spacing[b],
                             coef[b], buf, bres)
            evals[b] += nb_
            for k in range(nb_):
                i = bidx[k]
                sc = amp2[i] * bres[k]
                if sc < floor:
                    continue
                if size < cap:
                    heap_i[size] = i
                    heap_s[size] = sc
                    size += 1
                    sift_up(heap_i, heap_s, size - 1, ksq, kx, ky)
                elif better(sc, i, heap_s[0], heap_i[0], ksq, kx, ky):
                    heap_i[0] = i
                    heap_s[0] = sc
                    sift_down(heap_i, heap_s, size, ksq, kx, ky)
        counts[b] = size
        n = size
        while n > 0:
            out[b, n - 1] = heap_i[0]
            scores[b, n - 1] = heap_s[0]
            n -= 1
            heap_i[0] = heap_i[n]
            heap_s[0] = heap_s[n]
            sift_down(heap_i, heap_s, n, ksq, kx, ky)
    return out, scores, counts, evals


def budget_entries(width: int, height: int, channels: int, budget: float) -> int:
    """Most entries whose packed image keeps base plus sets within ``budget`` times the float32 texture.

    The base is a full pyramid (``sum W_L H_L`` texels); each image texel is 16 bytes
    and a row of the packed image is padded to whole entries (:func:`row_layout`).
    """
    original = width * height * channels * 4
    base = sum(w * h for w, h in level_sizes(width, height)) * channels * 4
    entry = 16 * texels_per_frequency(channels)
    room = budget * original - base
    if room < entry:
        return 0
    m = int(room // entry)
    while m > 0:  # padding: one entry short per row at most
        per_row, rows = row_layout(m)
        if per_row * rows * entry <= room:
            return m
        m -= 1
    return 0


@numba.njit(cache=True)
def _kth_smallest(vals, k):
    """The ``k``-th smallest of ``vals`` (1-based, ``k <= len``): one pass keeping the ``k`` smallest in a max-heap.

    A value enters the heap only when it beats the heap's largest, which in a cell's scan
    order happens O(k log(n / k)) times: cheaper than a quickselect's passes over a copy.
    """
    heap = np.empty(k)
    pos = np.empty(k, np.int64)  # the entries' positions (max_sift_* carry one; unread here)
    for i in range(k):  # heapify the first k
        heap[i] = vals[i]
        pos[i] = i
        max_sift_up(heap, pos, i)
    for i in range(k, vals.shape[0]):
        if vals[i] < heap[0]:
            heap[0] = vals[i]
            pos[0] = i
            max_sift_down(heap, pos, k)
    return heap[0]


@numba.njit(cache=True)
def _prefix_order(vals, depth):
    """Permutation putting the ``depth`` smallest ``vals`` first, sorted, and how many that is.

    Stable: ties keep their order, every value equal to the ``depth``-th joins the sorted
    prefix (so it may hold more than ``depth``), and the rest follows in its own order. So
    sorting a prefix, then a prefix of the rest, and so on, gives the same order as one
    stable sort of everything those prefixes hold.
    """
    n = vals.shape[0]
    if n <= depth:
        return np.argsort(vals, kind="mergesort"), n
    thr = _kth_smallest(vals, depth)
    perm = np.empty(n, np.int64)
    k = 0
    for i in range(n):  # the prefix, in scan order
        if vals[i] <= thr:
            perm[k] = i
            k += 1
    j = k
    for i in range(n):  # the rest, in scan order
        if vals[i] > thr:
            perm[j] = i
            j += 1
    top = perm[:k]
    perm[:k] = top[np.argsort(vals[top], kind="mergesort")]
    return perm, k


@numba.njit(cache=True)
def _sort_cells(order, amp2, cell_start, depth):
    """Put the ``depth`` largest ``amp2`` of each cell's slice of ``order`` first, sorted descending.

    Stable (ties keep the scan order), and the rest of a cell stays unsorted behind them.
    Returns each cell's sorted end; :func:`_extend` sorts further when a bin reads past it.
    """
    nc = cell_start.shape[0] - 1
    sorted_end = np.empty(nc, np.int64)
    for c in range(nc):
        a, b = cell_start[c], cell_start[c + 1]
        if b - a <= 1:
            sorted_end[c] = b
            continue
        seg = order[a:b].copy()
        p, k = _prefix_order(-amp2[seg], depth)
        order[a:b] = seg[p]
        sorted_end[c] = a + k
    return sorted_end


@numba.njit(cache=True)
def _extend(cand, cells, ksq, r):
    """Sort the next part of cell ``r`` (twice its sorted prefix, at least :data:`_FIRST_SORTED`).

    One permutation of the cell's unsorted rest, applied to every per-candidate array.
    """
    a, e, b = cells.start[r], cells.sorted_end[r], cells.start[r + 1]
    p, k = _prefix_order(-cand.amp2[e:b], max(2 * (e - a), _FIRST_SORTED))
    for arr in (cand.kx, cand.ky, cand.cx, cand.cy, ksq, cells.order):
        arr[e:b] = arr[e:b][p]
    for arrf in (cand.ox, cand.oy, cand.amp2):
        arrf[e:b] = arrf[e:b][p]
    cells.sorted_end[r] = e + k


@numba.njit(cache=True)
def _gather(order, kx, ky, amp2, width, height):
    """The live candidates in cell order as :class:`_Cand`: one pass instead of seven gathers.

    ``omega = 2 pi k / N`` with numpy's operations in numpy's order, so the same bits.
    """
    n = order.shape[0]
    out = _Cand(np.empty(n, np.int64), np.empty(n, np.int64), np.empty(n), np.empty(n), np.empty(n),
                np.empty(n, np.int64), np.empty(n, np.int64))
    two_pi = 2.0 * np.pi
    for j in range(n):
        i = order[j]
        x, y = kx[i], ky[i]
        out.kx[j] = x
        out.ky[j] = y
        out.ox[j] = two_pi * x / width
        out.oy[j] = two_pi * y / height
        out.amp2[j] = amp2[i]
        out.cx[j] = x % width
        out.cy[j] = y % height
    return out


def _celled(cands, width, height, floor, depth):
    """Candidate order for the selection: polar cells of the frequency half-plane, descending amplitude inside a cell.

    The scores are even in omega (``p^2``, ``q^2`` and cosines of ``p``), so a cell covers an
    angle interval of ``[0, pi)`` and its mirror. Candidates below ``floor`` (``amp^2``) are
    left out: no score of theirs reaches it. Returns the order, the candidates in that order
    (:class:`_Cand`), and the cells' offsets, inner radii, angle intervals and sorted ends.
    Grouping is a radix sort of the cell index and only the first ``min(depth,
    _FIRST_SORTED)`` candidates of each cell are sorted (a stable sort of all candidates by
    amplitude costs 3x as much, and an unstable one need not order equal amplitudes alike on
    every machine).
    """
    amp2 = cands.amp * cands.amp
    live = np.flatnonzero(amp2 >= floor) if floor > 0 else np.flatnonzero(amp2 > 0)
    ox = 2.0 * np.pi * cands.kx[live] / width
    oy = 2.0 * np.pi * cands.ky[live] / height
    rad2 = ox ** 2 + oy ** 2
    # Geometric rings from the lowest non-zero frequency out: every level's support (about
    # 2^-L radians a texel) gets rings of its own size; ring 0 holds DC.
    lo = 2.0 * np.pi / max(width, height)
    hi = max(math.sqrt(float(rad2.max(initial=0.0))), lo) * (1.0 + 1e-12)
    ratio = (hi / lo) ** (1.0 / (_RINGS - 1)) if hi > lo else 2.0
    with np.errstate(divide="ignore"):
        ring = np.floor(0.5 * np.log(rad2 / (lo * lo)) / math.log(ratio) * (1.0 - 1e-12)) + 1.0
    ring = np.clip(np.where(rad2 > 0, ring, 0.0), 0, _RINGS - 1).astype(np.int16)
    sector = np.minimum((np.mod(np.arctan2(oy, ox), np.pi) * (_SECTORS / np.pi)).astype(np.int16), _SECTORS - 1)
    cell = (ring * _SECTORS + sector).astype(np.int16)
    order = live[np.argsort(cell, kind="stable")]  # a radix sort for 16-bit keys
    cell_start = np.zeros(_RINGS * _SECTORS + 1, np.int64)
    np.cumsum(np.bincount(cell, minlength=_RINGS * _SECTORS), out=cell_start[1:])
    sorted_end = _sort_cells(order, amp2, cell_start, min(depth, _FIRST_SORTED))
    edges = np.concatenate([[0.0], lo * ratio ** np.arange(_RINGS - 1)])
    cells = np.arange(_RINGS * _SECTORS)
    cell_rho = edges[cells // _SECTORS]
    width_phi = np.pi / _SECTORS
    cell_phi = np.stack([(cells % _SECTORS) * width_phi, (cells % _SECTORS + 1) * width_phi], axis=1)
    cand = _gather(order, cands.kx, cands.ky, amp2, width, height)
    return order, cand, cell_start, cell_rho, cell_phi, sorted_end


def spline_sets(cands, *, base: SplineBase, angles: int, budget: float, terms: int | None,
                bin_floor: np.ndarray | None = None) -> SplineSets:
    """Rank every candidate in every bin and keep what the budget allows (module docstring).

    Parameters
    ----------
    cands : fourtex.preprocess.freqsets.Candidates
        Every canonical frequency (the split Nyquist halves included).
    base : SplineBase
        Resolved base parameters (the ``budget`` and ``terms`` fields are not read).
    angles : int
        Angle sectors A.
    budget : float
        Memory multiple of base plus sets (``inf``: no limit).
    terms : int or None
        Most entries per bin. None with an infinite budget keeps every candidate in every
        bin; otherwise scores below ``SCORE_FLOOR`` times the largest squared amplitude
        are not stored.
    bin_floor : ndarray (n_levels, elongations), optional
        The smallest score a bin of each (level, elongation) keeps, on top of that floor
        (``budget="auto"``, :mod:`fourtex.preprocess.spline_auto`).

    Returns
    -------
    SplineSets
        Entries best first within each bin, with their scores.
    """
    w, h = cands.width, cands.height
    nch = cands.spectrum.shape[2]
    n_levels = len(level_sizes(w, h))
    bins = spline_bins(n_levels, angles, base.elongations)
    smp = bin_samples(w, h, angles, base)
    rx, ry = response_tables(w, h, base.gammas)
    var = level_variances(w, h, base.gammas)
    amp_max2 = float(cands.amp.max(initial=0.0)) ** 2
    # No floor when everything is asked for: every frequency in every bin, the verification
    # mode whose sum is the band-limited truth (a pixel outside its bin's samples may need
    # a term whose sampled score underflowed to 0).
    floor = 0.0 if terms is None and not math.isfinite(budget) else SCORE_FLOOR * amp_max2
    n_live = int(np.count_nonzero(cands.amp * cands.amp >= floor)) if floor > 0 else int(np.count_nonzero(cands.amp))
    cap = n_live if terms is None else min(int(terms), n_live)
    max_evals = n_live if terms is None else max(EVAL_FACTOR * cap, MIN_EVALS)
    order, cand, cell_start, cell_rho, cell_phi, sorted_end = _celled(cands, w, h, floor, max(max_evals, 1))
    bin_level = np.array([L for _, L, _ in bins], np.int64)
    floors = np.full(len(bins), floor)
    if bin_floor is not None:  # each bin's own least worthwhile score (budget "auto")
        floors = np.maximum(floors, np.array([bin_floor[L, E] for _, L, E in bins]))
    if cap == 0 or not bins:
        sel = np.zeros((len(bins), 0), np.int64)
        scores = np.zeros((len(bins), 0))
        counts = np.zeros(len(bins), np.int64)
        evals = np.zeros(len(bins), np.int64)
    else:
        sel, scores, counts, evals = _select(
            cand,
            _Cells(cell_start, cell_rho, cell_phi, sorted_end, order), _Tables(rx, ry, var.min(axis=1)),
            _Bins(bin_level, smp.c, smp.s, smp.a1, smp.a2, smp.f, smp.half_spacing, smp.coef, smp.l1min, smp.l2min,
                  smp.theta, floors),
            _Run(n_levels, cap, max_evals))
    keep = np.arange(sel.shape[1])[None, :] < counts[:, None]
    limit = budget_entries(w, h, nch, budget) if math.isfinite(budget) else None
    if limit is not None and keep.sum() > limit:
        # One global threshold: the best `limit` scores of all bins (ties: bin order, then rank).
        flat = np.flatnonzero(keep.ravel())
        best = flat[np.argsort(-scores.ravel()[flat], kind="stable")[:limit]]
        keep = np.zeros(keep.size, bool)
        keep[best] = True
        keep = keep.reshape(sel.shape)
    counts = keep.sum(axis=1).astype(np.int64)
    chosen = order[sel[keep]]  # row-major: bin after bin, best first (a bin keeps a prefix)
    coef = cands.coef(chosen) if chosen.size else np.zeros((0, nch), complex)
    return SplineSets(bins, counts, cands.kx[chosen], cands.ky[chosen], coef, w, h, scores[keep], evals)


def score_all(cands, *, base: SplineBase, angles: int):
    """Every candidate's score in every bin, brute force: ``(B, M)`` (a cross-check of :func:`spline_sets`)."""
    w, h = cands.width, cands.height
    n_levels = len(level_sizes(w, h))
    bins = spline_bins(n_levels, angles, base.elongations)
    smp = bin_samples(w, h, angles, base)
    rx, ry = response_tables(w, h, base.gammas)
    ox = 2.0 * np.pi * cands.kx / w
    oy = 2.0 * np.pi * cands.ky / h
    amp2 = cands.amp ** 2
    out = np.zeros((len(bins), cands.size))
    cx, cy = np.mod(cands.kx, w), np.mod(cands.ky, h)
    for b, (_, L, _) in enumerate(bins):
        L1 = min(L + 1, n_levels - 1)
        for i in range(cands.size):
            r0 = rx[L, cx[i]] * ry[L, cy[i]]
            r1 = rx[L1, cx[i]] * ry[L1, cy[i]]
            out[b, i] = amp2[i] * _residual2(ox[i], oy[i], r0, r1, smp.c[b], smp.s[b], smp.a1[b], smp.a2[b],
                                             smp.f[b], smp.half_spacing[b], smp.coef[b])
    return out
