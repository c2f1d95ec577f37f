"""Row blocks on threads follow numba's thread count."""

from itertools import pairwise

import numba

from fourtex._kernels.threads import MIN_PARALLEL_ROWS, for_row_blocks


def _calls(n, **kw):
    seen = []
    for_row_blocks(lambda a, b: seen.append((a, b)), n, **kw)
    return sorted(seen)


def test_blocks_cover_the_rows_once():
    n = MIN_PARALLEL_ROWS * 3 + 7
    blocks = _calls(n, workers=2)
    assert blocks[0][0] == 0 and blocks[-1][1] == n and len(blocks) == 16
    assert all(b[1] == c[0] for b, c in pairwise(blocks))


def test_one_numba_thread_means_one_call():
    n = MIN_PARALLEL_ROWS * 3
    old = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        assert _calls(n) == [(0, n)]
    finally:
        numba.set_num_threads(old)
    if old > 1:
        assert len(_calls(n)) == 8 * old
