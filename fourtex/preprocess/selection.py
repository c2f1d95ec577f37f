"""The top-n selection of frequency sets: every bin's best out-of-band candidates, vectorised (docs/design.md §5).

A bin ``(a, L, S)`` ranks the candidates outside level L's band by the score

    s_k = log a_k - (sigma^2 / 2) (l1^2 p_k^2 + l2^2 q_k^2)      (footprint rank)
    s_k = log a_k                                                (magnitude rank)

with ``(p, q)`` the frequency ``omega_k`` rotated into the bin's footprint axes, and keeps
the best ``n`` in the *rank order*: higher score, then smaller ``|k|^2``, then smaller
``kx``, then smaller ``ky``. That order is total (no two candidates share ``(kx, ky)``),
so the kept set and its order are a function of the scores alone, whatever finds them.

Finding them without scoring every candidate in every bin: the candidates are grouped
into *tiles*, small rectangles of the frequency plane (about ``TILE_MEMBERS`` each). A
tile's largest ``log a_k`` outside the bin's band, minus the least penalty any point of its
rectangle can have, bounds its members' scores in that bin from above. Per bin,

1. the members of the few tiles of highest bound are scored; the ``n``-th best of those
   scores, ``T0``, bounds the bin's true ``n``-th best score from below (when they hold
   fewer than ``n`` candidates, ``T0`` is the ``n``-th best of the tiles' *floors*, a lower
   bound of each tile's best member);
2. every tile whose bound reaches ``T0`` is scored; no other can hold a winner;
3. of the candidates scoring at least ``T0``, those reaching the bin's ``n``-th best (ties
   kept) are sorted in rank order: the first ``n`` are the bin's set.

All bins go through each step together, as whole-array operations (the bins x tiles bounds
are one array); bins are grouped only so that step 2 stays within ``CHUNK`` scores.

Scores are computed with exactly the floating-point operations of the per-bin heap scan
this replaces (issue 21), so its sets come out bit for bit (``tests/preprocess/
test_selection.py`` keeps that scan as the oracle). Candidates of zero amplitude score
``-inf`` in every bin; they fill a bin only when it has fewer than ``n`` others, in rank
order (``|k|^2``, ``kx``, ``ky``), as the scan did.
"""

from __future__ import annotations

import math

import numpy as np

#: Candidates per tile (about): few enough that a bin's winners fill few tiles, enough that
#: the bound of every tile in every bin stays one cheap array (260 bins x 4,096 tiles for a
#: 1024x1024 texture).
TILE_MEMBERS = 128
#: Most tiles: the bounds array is bins x tiles.
MAX_TILES = 4096
#: The first threshold scores at least this many candidates per entry kept (step 1 of the
#: module docstring), from at least MIN_PROBE_TILES tiles.
PROBE_PER_ENTRY = 8
MIN_PROBE_TILES = 4
#: Candidate scores evaluated at once in step 2 (bounds the working set of "all").
CHUNK = 1 << 21
#: Relative slack subtracted from a tile's least penalty, so that rounding in the bound
#: never excludes a candidate whose rounded score reaches the threshold.
_SLACK = 2.0 ** -40


def select_top(kx, ky, amp, width: int, height: int, limits, geom, cap: int, *, footprint: bool,
               half_sigma2: float):
    """The best ``cap`` out-of-band candidates of every bin, in rank order.

    Parameters
    ----------
    kx, ky : ndarray (M,) int64
        Candidate frequencies (level-0 units).
    amp : ndarray (M,) float64
        Ranking amplitudes ``a_k`` (>= 0).
    width, height : int
        Level-0 size.
    limits : ndarray (B, 2) int64
        Per bin, the largest ``|kx|``, ``|ky|`` inside its level's band.
    geom : ndarray (B, 3) float64
        Per bin, the footprint angle (radians) and the axes ``l1``, ``l2``.
    cap : int
        Entries per bin.
    footprint : bool
        Footprint rank (else magnitude rank).
    half_sigma2 : float
        ``sigma^2 / 2``.

    Returns
    -------
    sel : ndarray (B, cap) int64
        Candidate indices, best first; entries past ``count`` are 0.
    count : ndarray (B,) int64
    """
    nb = limits.shape[0]
    sel = np.zeros((nb, cap), np.int64)
    count = np.zeros(nb, np.int64)
    if nb == 0 or kx.size == 0:
        return sel, count
    with np.errstate(divide="ignore"):
        log_amp = np.log(amp)  # zero amplitude ranks last (-inf)
    live = np.flatnonzero(log_amp > -np.inf)
    bins = _BinTerms(geom, limits, half_sigma2, footprint)
    if live.size and cap >= live.size:
        _rank_everything(kx[live], ky[live], log_amp[live], width, height, bins, live, sel, count)
    elif live.size:
        # radians per texel of one unit of kx, ky; omega as the scan computed it, element for element
        fx, fy = 2.0 * np.pi / width, 2.0 * np.pi / height
        tiles = _Tiles(kx[live], ky[live], log_amp[live], fx, fy, width, height)
        bound = tiles.bounds(bins)
        t0 = _probe_thresholds(tiles, bins, bound, cap)
        weak = np.flatnonzero(t0 == -np.inf)
        if weak.size and tiles.size >= cap:  # cap tiles each holding a member scoring at least its floor
            floor = tiles.floors(bins, weak)
            t0[weak] = np.partition(floor, tiles.size - cap, axis=1)[:, tiles.size - cap]
        for rows in _chunks(bound, t0, tiles.width):
            _rank_chunk(tiles, bins, bound, t0, rows, cap, live, sel, count)
    if np.any(count < cap) and live.size < kx.size:
        _fill_with_zero_amplitude(kx, ky, np.flatnonzero(log_amp == -np.inf), bins, cap, sel, count)
    return sel, count


class _BinTerms:
    """Per bin: rotation, penalty weights and band limits, as the scan computed them."""

    def __init__(self, geom, limits, half_sigma2: float, footprint: bool):
        self.footprint = footprint
        self.c = np.array([math.cos(t) for t in geom[:, 0]])  # libm, as the scan's math.cos
        self.s = np.array([math.sin(t) for t in geom[:, 0]])
        self.a1 = half_sigma2 * geom[:, 1] * geom[:, 1]
        self.a2 = half_sigma2 * geom[:, 2] * geom[:, 2]
        self.mx, self.my = limits[:, 0], limits[:, 1]
        self.bands, band = np.unique(limits, axis=0, return_inverse=True)
        self.band = band.ravel()  # which distinct band each bin's level has
        self.angles, angle = np.unique(np.stack([self.c, self.s], 1), axis=0, return_inverse=True)
        self.angle = angle.ravel()

    def scores(self, r, wx, wy, log_amp):
        """Scores in bins ``r`` (a column of bin indices against rows of candidates).

        The scan's ``log_amp - ((a1 p) p + (a2 q) q)``, ``p = c wx + s wy``, ``q = (-s) wx + c wy``,
        operation for operation (in place, to spare temporaries).
        """
        if not self.footprint:
            return log_amp
        c, s = self.c[r], self.s[r]
        p = c * wx
        p += s * wy
        q = -s * wx
        q += c * wy
        pen = self.a1[r] * p
        pen *= p
        q2 = self.a2[r] * q
        q2 *= q
        pen += q2
        return np.subtract(log_amp, pen, out=pen)

    def outside(self, r, kx, ky):
        """Whether candidates lie outside the band of bins ``r``'s level."""
        return (np.abs(kx) > self.mx[r]) | (np.abs(ky) > self.my[r])


class _Tiles:
    """The candidates of non-zero amplitude grouped into rectangles of the frequency plane.

    Per tile ``t``, padded to ``width`` members: ``index`` (candidate index among those
    given, -1 pads), ``kx``, ``ky``, ``wx``, ``wy`` (``omega``), ``log_amp`` (NaN pads, so a
    pad never reaches a threshold) and ``ksq``; ``top`` its largest log-amplitude, the
    rectangle ``wx0..wx1 x wy0..wy1`` of its ``omega`` and the range of its ``|kx|``, ``|ky|``.
    """

    def __init__(self, kx, ky, log_amp, fx, fy, width: int, height: int):
        # square tiles in omega over the half plane (2 pi^2 rad^2), about TILE_MEMBERS candidates
        # each: the count follows the candidates of non-zero amplitude (a tiled texture's
        # spectrum is zero off a lattice)
        n = min(MAX_TILES, max(1, kx.size // TILE_MEMBERS))
        side = math.sqrt(2.0 * math.pi ** 2 / n) / (2.0 * math.pi)
        tx, ty = max(1, round(side * width)), max(1, round(side * height))
        cols = width // tx + 2
        tid = ((ky + height // 2) // ty) * cols + (kx + width // 2) // tx
        small = np.int16 if tid.max() < 2**15 else np.int32  # 16-bit keys sort by radix
        order = np.argsort(tid.astype(small), kind="stable")
        tid = tid[order]
        starts = np.flatnonzero(np.r_[True, tid[1:] != tid[:-1]])
        counts = np.diff(np.r_[starts, tid.size])
        self.size, self.width = starts.size, int(counts.max())
        slot = np.repeat(np.arange(self.size) * self.width - starts, counts) + np.arange(tid.size)

        def padded(values, fill):
            out = np.full(self.size * self.width, fill, values.dtype)
            out[slot] = values[order]
            return out.reshape(self.size, self.width)

        self.index = padded(np.arange(kx.size, dtype=np.int32 if kx.size < 2**31 else np.int64), -1)
        small = np.int32 if max(width, height) < 2**31 else np.int64
        self.kx, self.ky = padded(kx.astype(small), 0), padded(ky.astype(small), 0)
        self.wx, self.wy = fx * self.kx, fy * self.ky  # the scan's fx * kx[i]: int to float is exact
        self.log_amp = padded(log_amp, np.nan)
        self.top = np.maximum.reduceat(log_amp[order], starts)
        # each tile's nominal rectangle of integer frequencies (it holds its members)
        gy, gx = np.divmod(tid[starts], cols)
        kx0, ky0 = gx * tx - width // 2, gy * ty - height // 2
        kx1, ky1 = kx0 + (tx - 1), ky0 + (ty - 1)
        self.wx0, self.wx1, self.wy0, self.wy1 = fx * kx0, fx * kx1, fy * ky0, fy * ky1
        self.kxmax, self.kymax = np.maximum(-kx0, kx1), np.maximum(-ky0, ky1)
        self.kxmin = np.where((kx0 <= 0) & (kx1 >= 0), 0, np.minimum(np.abs(kx0), np.abs(kx1)))
        self.kymin = np.where((ky0 <= 0) & (ky1 >= 0), 0, np.minimum(np.abs(ky0), np.abs(ky1)))

    def top_outside(self, mx: int, my: int) -> np.ndarray:
        """Per tile, the largest log-amplitude of its members outside the band ``|kx| <= mx, |ky| <= my``
        (-inf for a tile within it): tiles across the band's edge are looked into."""
        top = self.top.copy()
        inside = (self.kxmax <= mx) & (self.kymax <= my)
        top[inside] = -np.inf
        edge = np.flatnonzero(~inside & (self.kxmin <= mx) & (self.kymin <= my))
        if edge.size:
            out = (np.abs(self.kx[edge]) > mx) | (np.abs(self.ky[edge]) > my)
            top[edge] = np.max(np.where(out & (self.index[edge] >= 0), self.log_amp[edge], -np.inf), axis=1)
        return top

    def bounds(self, bins: _BinTerms) -> np.ndarray:
        """(B, tiles): an upper bound of every out-of-band member's score in every bin (-inf for a
        tile without such members)."""
        tops = np.stack([self.top_outside(int(mx), int(my)) for mx, my in bins.bands])
        out = tops[bins.band]
        if bins.footprint:
            # least penalty over each tile's rectangle, a hair low so rounding never makes it exceed a member's
            a1, a2 = bins.a1 * (1.0 - _SLACK), bins.a2 * (1.0 - _SLACK)
            for j, (c, s) in enumerate(bins.angles):
                rows = np.flatnonzero(bins.angle == j)
                p2, q2 = _square_range(c, s, self)[0], _square_range(-s, c, self)[0]
                out[rows] -= a1[rows, None] * p2 + a2[rows, None] * q2
        return out

    def floors(self, bins: _BinTerms, rows) -> np.ndarray:
        """(len(rows), tiles): a lower bound of the best out-of-band member's score in bins ``rows``."""
        out = np.stack([self.top_outside(int(bins.mx[r]), int(bins.my[r])) for r in rows])
        if bins.footprint:
            for i, r in enumerate(rows):
                c, s = bins.c[r], bins.s[r]
                most = bins.a1[r] * _square_range(c, s, self)[1] + bins.a2[r] * _square_range(-s, c, self)[1]
                out[i] -= most * (1.0 + _SLACK)
        return out


def _square_range(c: float, s: float, t: _Tiles):
    """Per tile, the least and the largest ``(c wx + s wy)^2`` over its rectangle."""
    lo = np.minimum(c * t.wx0, c * t.wx1) + np.minimum(s * t.wy0, s * t.wy1)
    hi = np.maximum(c * t.wx0, c * t.wx1) + np.maximum(s * t.wy0, s * t.wy1)
    least = np.where(lo > 0, lo, np.where(hi < 0, -hi, 0.0))
    return least * least, np.maximum(lo * lo, hi * hi)


def _probe_thresholds(tiles: _Tiles, bins: _BinTerms, bound, cap: int) -> np.ndarray:
    """Per bin, the ``cap``-th best score among the members of its best-bounded tiles (-inf when
    they hold fewer than ``cap`` out-of-band candidates): a lower bound of the bin's own."""
    nb, nt = bound.shape
    k = min(nt, max(MIN_PROBE_TILES, math.ceil(PROBE_PER_ENTRY * cap / (tiles.index.size / nt))))
    if k * tiles.width < cap:
        return np.full(nb, -np.inf)
    best = np.argpartition(-bound, k - 1, axis=1)[:, :k] if k < nt else np.broadcast_to(np.arange(nt), (nb, nt))
    r = np.arange(nb)[:, None, None]
    sc = bins.scores(r, tiles.wx[best], tiles.wy[best], tiles.log_amp[best])
    ok = bins.outside(r, tiles.kx[best], tiles.ky[best]) & (tiles.index[best] >= 0)
    sc = np.where(ok, sc, -np.inf).reshape(nb, -1)
    return np.partition(sc, sc.shape[1] - cap, axis=1)[:, sc.shape[1] - cap]


def _chunks(bound, t0, width: int):
    """Bins in groups whose tiles to score hold about CHUNK candidates at most (one bin at least)."""
    per_bin = np.count_nonzero(bound >= t0[:, None], axis=1) * width
    start, total = 0, 0
    for r, n in enumerate(per_bin.tolist()):
        if total and total + n > CHUNK:
            yield np.arange(start, r)
            start, total = r, 0
        total += n
    yield np.arange(start, per_bin.size)


def _rank_chunk(tiles: _Tiles, bins: _BinTerms, bound, t0, rows, cap: int, live, sel, count) -> None:
    """Steps 2 and 3 of the module docstring for the bins ``rows``; fills ``sel`` and ``count``."""
    rr, tt = np.nonzero(bound[rows] >= t0[rows, None])
    if rr.size == 0:
        return
    rr = rows[rr]
    sc = bins.scores(rr[:, None], tiles.wx[tt], tiles.wy[tt], tiles.log_amp[tt])
    pr, pc = np.nonzero(sc >= t0[rr, None])  # pads are NaN: never
    b, t, s = rr[pr], tt[pr], sc[pr, pc]
    kx, ky = tiles.kx[t, pc].astype(np.int64), tiles.ky[t, pc].astype(np.int64)
    out = bins.outside(b, kx, ky)
    b, t, pc, s, kx, ky = b[out], t[out], pc[out], s[out], kx[out], ky[out]
    out = np.empty(b.size, bool)
    # per bin, the cap-th best of what is left: only candidates reaching it are ranked (ties kept)
    first = np.searchsorted(b, rows)
    last = np.searchsorted(b, rows, side="right")
    for f, e in zip(first.tolist(), last.tolist(), strict=True):
        if e - f > cap:
            seg = s[f:e]
            out[f:e] = seg >= np.partition(seg, e - f - cap)[e - f - cap]
        else:
            out[f:e] = True
    b, t, pc, s, kx, ky = b[out], t[out], pc[out], s[out], kx[out], ky[out]
    order = np.lexsort((ky, kx, kx * kx + ky * ky, -s, b))
    b, i = b[order], tiles.index[t[order], pc[order]]
    pos = np.arange(b.size) - np.searchsorted(b, b)  # rank within the bin
    top = pos < cap
    sel[b[top], pos[top]] = live[i[top]]
    count[rows] = np.minimum(np.bincount(b, minlength=sel.shape[0])[rows], cap)


def _rank_everything(kx, ky, log_amp, width: int, height: int, bins: _BinTerms, live, sel, count) -> None:
    """Every bin keeps all its out-of-band candidates (``--frequencies all``): no bound can prune, so
    each bin sorts its scores once, ties already in rank order (one sort of the candidates by
    ``|k|^2``, ``kx``, ``ky`` for all bins), instead of one five-key sort of every bin's entries."""
    tie = np.lexsort((ky, kx, kx * kx + ky * ky))
    kx, ky, log_amp = kx[tie], ky[tie], log_amp[tie]
    wx, wy = (2.0 * np.pi / width) * kx, (2.0 * np.pi / height) * ky
    for r in range(sel.shape[0]):
        out = np.flatnonzero(bins.outside(r, kx, ky))
        sc = bins.scores(r, wx[out], wy[out], log_amp[out])
        order = out[np.argsort(-sc, kind="stable")]  # stable: equal scores stay in tie order
        sel[r, :order.size] = live[tie[order]]
        count[r] = order.size


def _fill_with_zero_amplitude(kx, ky, zero, bins: _BinTerms, cap: int, sel, count) -> None:
    """Bins with fewer than ``cap`` entries take zero-amplitude candidates after them, in rank order."""
    zero = zero[np.lexsort((ky[zero], kx[zero], kx[zero] * kx[zero] + ky[zero] * ky[zero]))]
    cache: dict = {}
    for r in np.flatnonzero(count < cap):
        key = (int(bins.mx[r]), int(bins.my[r]))
        if key not in cache:
            out = (np.abs(kx[zero]) > key[0]) | (np.abs(ky[zero]) > key[1])
            cache[key] = zero[np.flatnonzero(out)[:cap]]
        extra = cache[key][: cap - count[r]]
        sel[r, count[r]:count[r] + extra.size] = extra
        count[r] += extra.size
