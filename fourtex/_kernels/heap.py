"""Binary heaps for the selections.

A bounded min-heap of candidate frequencies, worst kept at the root, for top-n selection.
Order (:func:`better`): higher score, then smaller ``|k|^2``, then smaller ``kx``, then
smaller ``ky`` -- deterministic ties, so equal-magnitude frequencies (stripes) are
always kept in the same order.

And a plain max-heap of float keys carrying an index each (:func:`max_sift_up`,
:func:`max_sift_down`): the spline selection's heap of cells by bound and its k-th
smallest amplitude of a cell.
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


@numba.njit(cache=True, inline="always")
def max_sift_up(key, idx, j):
    """Move entry ``j`` of the max-heap ``key`` (with its ``idx``) up to its place."""
    while j > 0:
        p = (j - 1) // 2
        if key[p] < key[j]:
            key[p], key[j] = key[j], key[p]
            idx[p], idx[j] = idx[j], idx[p]
            j = p
        else:
            break


@numba.njit(cache=True, inline="always")
def max_sift_down(key, idx, n):
    """Move the root of the max-heap ``key[:n]`` (with its ``idx``) down to its place."""
    j = 0
    while True:
        lch = 2 * j + 1
        if lch >= n:
            break
        big = lch
        if lch + 1 < n and key[lch + 1] > key[lch]:
            big = lch + 1
        if key[big] > key[j]:
            key[big], key[j] = key[j], key[big]
            idx[big], idx[j] = idx[j], idx[big]
            j = big
        else:
            break
