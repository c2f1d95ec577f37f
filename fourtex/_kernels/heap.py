"""A bounded min-heap of candidate frequencies, worst kept at the root, for top-n selection.

Order (:func:`better`): higher score, then smaller ``|k|^2``, then smaller ``kx``, then
smaller ``ky`` -- deterministic ties, so equal-magnitude frequencies (stripes) are
always kept in the same order.
"""

from __future__ import annotations

import numba


@numba.njit(cache=True, inline="always")
def better(sa, ia, sb, ib, ksq, kx, ky):
    """Rank order: higher score, then smaller |k|^2, then smaller kx, then smaller ky."""
    if sa != sb:
        return sa > sb
    if ksq[ia] != ksq[ib]:
        return ksq[ia] < ksq[ib]
    if kx[ia] != kx[ib]:
        return kx[ia] < kx[ib]
    return ky[ia] < ky[ib]


@numba.njit(cache=True)
def sift_up(hi, hs, j, ksq, kx, ky):
    while j > 0:
        p = (j - 1) // 2
        if better(hs[p], hi[p], hs[j], hi[j], ksq, kx, ky):
            hi[p], hi[j] = hi[j], hi[p]
            hs[p], hs[j] = hs[j], hs[p]
            j = p
        else:
            break


@numba.njit(cache=True)
def sift_down(hi, hs, n, ksq, kx, ky):
    j = 0
    while True:
        lch = 2 * j + 1
        if lch >= n:
            break
        worst = lch
        rch = lch + 1
        if rch < n and better(hs[lch], hi[lch], hs[rch], hi[rch], ksq, kx, ky):
            worst = rch
        if better(hs[j], hi[j], hs[worst], hi[worst], ksq, kx, ky):
            hi[j], hi[worst] = hi[worst], hi[j]
            hs[j], hs[worst] = hs[worst], hs[j]
            j = worst
        else:
            break
