"""The Fourier filter at the extremes of its Jacobians: huge columns keep their direction and their small entries.

Every filter's extremes (coordinates of 2^63 and 1e300, Jacobian entries at the float32
limit and beyond) are tested for every registered filter in test_contract.py, generated
from the registry.
"""

import numpy as np
import pytest

from fourtex.sampling.filters import sample
from helpers import huge_column_case

PRECISIONS = ["float64", "float32"]
#: float32 kernels are within this of float64 for unit-range textures (README).
F32 = 2e-5


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("column", [(1.0, 2.0), (1.0, 1.0), (1.0, 0.5)])
def test_fourier_huge_column_keeps_its_direction(column, precision):
    # A footprint 1e39 texels long along (1, 2) still passes the frequencies orthogonal to
    # it (kx = -2 ky on a square texture), so the value at 1e39 or 1e300 is the value at
    # 1e30 (past every level and every other S_k). Clipping each entry at the float32 limit
    # turned (1e39, 2e39) into (c, c) and passed (k, -k) instead: float32 off by 0.08.
    t, tex, s, tt, J = huge_column_case(column)
    want = sample("fourier", tex, s, tt, J(1e30))
    assert np.abs(want - t.mean()).max() > 1e-2  # the orthogonal terms matter
    tol = 1e-12 if precision == "float64" else F32
    for big in (1e39, 1e300):
        np.testing.assert_allclose(sample("fourier", tex, s, tt, J(big), precision=precision), want, rtol=0,
                                   atol=tol, err_msg=f"big={big}")
    # The directions differ: what passes along (1, 2) is not what passes along (1, 1).
    other = (1.0, 1.0) if column != (1.0, 1.0) else (1.0, 2.0)
    t2, tex2, s2, tt2, J2 = huge_column_case(other)
    assert np.abs(sample("fourier", tex2, s2, tt2, J2(1e30)) - want).max() > 1e-3


@pytest.mark.parametrize("precision", PRECISIONS)
def test_fourier_huge_entry_keeps_the_small_one_beside_it(precision):
    # J = [[0.3, 0.6], [big, 0]]: the first column is (0.3, big). Terms with omega_y = 0
    # see only 0.3 and 0.6 and pass; every other one is gone from big = 1e30 on. Scaling
    # the column by a power of two to keep big representable used to scale its 0.3 too
    # (float32 past 2e37, float64 past 1.1e307), so those terms were under-suppressed.
    t, tex, s, tt, _ = huge_column_case((1.0, 1.0))

    def J(big):
        return np.array([[[0.3, 0.6], [big, 0.0]]]).repeat(4, 0)

    want = sample("fourier", tex, s, tt, J(1e30))
    assert np.abs(want - t.mean()).max() > 1e-2  # the passing terms matter
    tol = 1e-12 if precision == "float64" else F32
    for big in (1e39, 1e300, 1e308, -1e308):
        np.testing.assert_allclose(sample("fourier", tex, s, tt, J(big), precision=precision), want,
                                   rtol=0, atol=tol, err_msg=f"big={big}")
