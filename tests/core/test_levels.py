"""One rule for MIP level sizes and the level-0 blocks under each texel."""

import numpy as np
import pytest

from fourtex.core.levels import block_bounds, level_sizes
from fourtex.preprocess.boxpyramid import box_pyramid


def test_level_sizes_any_size():
    assert level_sizes(1, 1) == [(1, 1)]
    assert level_sizes(7, 1) == [(7, 1), (3, 1), (1, 1)]
    assert level_sizes(127, 61)[-1] == (1, 1)
    assert level_sizes(191, 384)[1] == (95, 192)
    with pytest.raises(ValueError):
        level_sizes(3, 0)
    with pytest.raises(ValueError):
        level_sizes(0, 4)


@pytest.mark.parametrize("W,H,expect", [
    (1, 1, [(1, 1)]),
    (8, 2, [(8, 2), (4, 1), (2, 1), (1, 1)]),
    (7, 13, [(7, 13), (3, 6), (1, 3), (1, 1)]),
    (1, 5, [(1, 5), (1, 2), (1, 1)]),
])
def test_level_sizes_match_the_box_pyramid(W, H, expect):
    assert level_sizes(W, H) == expect
    assert [lv.shape[1::-1] for lv in box_pyramid(np.zeros((H, W, 2)))] == expect


@pytest.mark.parametrize("w,h", [(1, 1), (1, 9), (9, 1), (7, 13), (256, 256), (1024, 3), (6, 10)])
def test_level_sizes_are_max_1_shifted(w, h):
    sizes = level_sizes(w, h)
    assert sizes[0] == (w, h) and sizes[-1] == (1, 1)
    assert [s for s in sizes[:-1] if s == (1, 1)] == []
    for L, (wl, hl) in enumerate(sizes):
        assert (wl, hl) == (max(1, w >> L), max(1, h >> L))


@pytest.mark.parametrize("n", [1, 2, 3, 7, 13, 64, 100, 1023])
def test_block_bounds_partition_every_level(n):
    for L in range(0, 12):
        nl = max(1, n >> L)
        b = block_bounds(n, nl)
        assert b[0] == 0 and b[-1] == n and np.all(np.diff(b) >= 1)
        # every level-0 index is in exactly one block, and the inverse map agrees
        owner = np.repeat(np.arange(nl), np.diff(b))
        np.testing.assert_array_equal(owner, ((np.arange(n) + 1) * nl - 1) // n)
        if n & (n - 1) == 0 and nl > 1:
            np.testing.assert_array_equal(np.diff(b), n // nl)  # power of two: 2^L blocks
