"""The spline scheme's sets: exact ranking, budget and selection rules (docs/spline.md §3)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import fourtex.preprocess.spline_sets as spline_sets_module
from fourtex.core.levels import level_sizes
from fourtex.formats.spline_layout import SplineBase, row_layout, to_spline_image
from fourtex.preprocess.freqsets import candidates
from fourtex.preprocess.spectrum import dft2
from fourtex.preprocess.spline import level_gammas
from fourtex.preprocess.spline_sets import (
    SCORE_FLOOR,
    _celled,
    _kth_smallest,
    _prefix_order,
    budget_entries,
    score_all,
    spline_sets,
)


def base_for(h, w, **kw):
    d = dict(gammas=tuple(level_gammas(len(level_sizes(w, h)), 0.9, 1.4)), lod_shift=1.0, anisotropy=4.0,
             probes=6, elongations=5, budget=2.0, terms=16)
    d.update(kw)
    return SplineBase(**d)


def textures(rng):
    y, x = np.mgrid[0:16, 0:16] / 16.0
    stripes = np.where(np.sin(2 * np.pi * 4 * x) > 0, 1.0, 0.0)[:, :, None].repeat(3, 2)  # equal-magnitude ties
    yield "stripes", stripes
    yield "noise", rng.random((12, 20, 3))
    yield "smooth", (np.sin(7 * x[:9, :7] + 3 * y[:9, :7]))[:, :, None] + 0.1 * rng.random((9, 7, 1))


@pytest.mark.parametrize("terms", [1, 16])
def test_selection_is_the_top_of_the_brute_force_ranking(terms, rng):
    for name, t in textures(rng):
        h, w = t.shape[:2]
        c = candidates(dft2(t), w)
        base = base_for(h, w)
        sets = spline_sets(c, base=base, angles=4, budget=np.inf, terms=terms)
        scores = score_all(c, base=base, angles=4)
        floor = SCORE_FLOOR * float((c.amp ** 2).max())
        off = sets.offsets
        for b in range(len(sets.bins)):
            sc = scores[b]
            idx = np.flatnonzero(sc >= floor)
            order = idx[np.lexsort((c.ky[idx], c.kx[idx], c.kx[idx] ** 2 + c.ky[idx] ** 2, -sc[idx]))][:terms]
            got = list(zip(sets.kx[off[b]:off[b + 1]], sets.ky[off[b]:off[b + 1]], strict=True))
            assert got == list(zip(c.kx[order], c.ky[order], strict=True)), (name, sets.bins[b])
            assert np.allclose(sets.score[off[b]:off[b + 1]], sc[order], rtol=1e-12)


@pytest.mark.parametrize("budget", [1.4, 2.0, 3.0])
def test_budget_keeps_the_best_scores_of_all_bins_and_fits(budget, rng):
    t = rng.random((32, 32, 3))
    c = candidates(dft2(t), 32)
    base = base_for(32, 32)
    free = spline_sets(c, base=base, angles=4, budget=np.inf, terms=64)
    kept = spline_sets(c, base=base, angles=4, budget=budget, terms=64)
    limit = budget_entries(32, 32, 3, budget)
    assert kept.entries == min(limit, free.entries)
    threshold = np.sort(free.score)[::-1][kept.entries - 1]
    assert np.all(kept.score >= threshold)
    # each bin keeps a prefix of its own ranking
    fo, ko = free.offsets, kept.offsets
    for b in range(len(free.bins)):
        n = kept.count[b]
        assert np.array_equal(kept.kx[ko[b]:ko[b] + n], free.kx[fo[b]:fo[b] + n])
    # and the memory it costs stays within the budget
    img = to_spline_image(kept)
    base_bytes = sum(w * h for w, h in level_sizes(32, 32)) * 3 * 4
    assert base_bytes + img.size * 4 <= budget * 32 * 32 * 3 * 4


def test_budget_below_the_base_stores_nothing(rng):
    t = rng.random((16, 16, 1))
    sets = spline_sets(candidates(dft2(t), 16), base=base_for(16, 16), angles=4, budget=1.2, terms=64)
    assert sets.entries == 0 and np.all(sets.count == 0)


def test_everything_keeps_every_candidate_in_every_bin(rng):
    t = rng.random((8, 6, 2))
    c = candidates(dft2(t), 6)
    sets = spline_sets(c, base=base_for(8, 6), angles=2, budget=np.inf, terms=None)
    live = int(np.count_nonzero(c.amp > 0))
    assert np.all(sets.count == live)


def test_no_entries_is_one_zero_texel_row():
    assert row_layout(0) == (1, 1)


@pytest.mark.parametrize("m", [1, 511, 512, 513, 5000])
def test_row_layout_pads_less_than_one_entry_a_row(m):
    per_row, rows = row_layout(m)
    assert per_row <= 512 and per_row * rows >= m and per_row * rows - m < rows


# The cells' lazily extended sort (spline_sets._prefix_order / _extend): a prefix sorted, then
# a prefix of the rest, and so on, must read exactly like one stable sort of the cell.
@settings(max_examples=200, deadline=None)
@given(st.lists(st.sampled_from([0.0, -1.0, -2.5, -3.0, -1e-300]) | st.floats(-10.0, 0.0), min_size=1, max_size=300),
       st.integers(1, 64))
def test_prefix_order_chunks_read_as_one_stable_sort(values, depth):
    vals = np.array(values)
    n = vals.size
    perm, k = _prefix_order(vals, depth)
    stable = np.argsort(vals, kind="stable")
    thr = np.sort(vals)[min(depth, n) - 1]
    assert k == np.count_nonzero(vals <= thr) and k >= min(depth, n)
    assert np.array_equal(perm[:k], stable[:k])
    rest = np.flatnonzero(vals > thr)
    assert np.array_equal(perm[k:], rest)  # the rest in scan order
    # Extending chunk by chunk (each twice the sorted part) reproduces the whole stable order.
    order = np.arange(n)[perm]
    done = k
    while done < n:
        p, k2 = _prefix_order(vals[order[done:]], max(2 * done, 32))
        order[done:] = order[done:][p]
        done += k2
    assert np.array_equal(order, stable)


def test_kth_smallest_matches_a_sort(rng):
    for n in (1, 2, 33, 1000):
        v = rng.integers(0, 7, n).astype(float) if n > 2 else rng.random(n)
        for k in {1, n // 2 or 1, n}:
            assert _kth_smallest(v, k) == np.sort(v)[k - 1]


@pytest.mark.parametrize(("shape", "terms", "budget"), [((64, 128), 100, np.inf), ((64, 128), 100, 3.0),
                                                       ((32, 256), 64, 3.0)])
def test_cells_sorted_on_demand_select_what_fully_sorted_cells_select(shape, terms, budget, rng, monkeypatch):
    # Flat noise: thousands of candidates share 512 cells and a bin keeping ~100 reads past the
    # 32 candidates each cell sorts before the selection (kept entries sit up to 54 deep), so
    # cells are sorted further as bins read them. Sorting every cell to the read limit first
    # (as before) must give the same entries, scores and evaluation counts.
    t = rng.random(shape + (1,))
    h, w = shape
    c = candidates(dft2(t), w)
    base = base_for(h, w, terms=terms)
    lazy = spline_sets(c, base=base, angles=2, budget=budget, terms=terms)
    monkeypatch.setattr(spline_sets_module, "_FIRST_SORTED", 10**9)
    full = spline_sets(c, base=base, angles=2, budget=budget, terms=terms)
    for name in ("count", "kx", "ky", "coef", "score", "evaluations"):
        assert np.array_equal(getattr(lazy, name), getattr(full, name)), name
    floor = SCORE_FLOOR * float((c.amp ** 2).max())
    order, _, start, *_ = _celled(c, w, h, floor, 1)
    rank = np.empty(c.size, np.int64)
    for r in range(start.size - 1):  # each candidate's rank by amplitude inside its cell
        seg = order[start[r]:start[r + 1]]
        rank[seg[np.argsort(-(c.amp[seg] ** 2), kind="stable")]] = np.arange(seg.size)
    where = {(int(a), int(b)): i for i, (a, b) in enumerate(zip(c.kx, c.ky, strict=True))}
    kept = np.array([where[(int(a), int(b))] for a, b in zip(lazy.kx, lazy.ky, strict=True)])
    assert rank[kept].max() >= 32  # bins did read past the first sorted part
