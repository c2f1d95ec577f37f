"""major_axis is svd2's l1, bit for bit."""

import numpy as np
from numba import njit

from fourtex._kernels.linalg import major_axis, svd2


@njit
def _both(J, a, b):
    for n in range(J.shape[0]):
        a[n] = major_axis(J[n, 0, 0], J[n, 0, 1], J[n, 1, 0], J[n, 1, 1])
        b[n] = svd2(J[n, 0, 0], J[n, 0, 1], J[n, 1, 0], J[n, 1, 1])[0]


def test_major_axis_is_svd2_l1_bit_for_bit():
    rng = np.random.default_rng(3)
    J = rng.normal(0, 1, (50_000, 2, 2)) * np.exp2(rng.uniform(-1070, 1020, (50_000, 1, 1)))
    J[::7, 1] = 0.0  # rank 1
    J[::11] = J[::11, ::-1]  # mirrored
    hard = np.array([np.zeros((2, 2)), [[2.0, 4.0], [3.0, 6.0]], [[1e3, 0.0], [0.0, 1e-3]],
                     [[1e-12, 1e-12], [-1e-12, 1e-12]], [[1e12, 3e11], [-2e11, 1e12]],
                     [[1e12, 1e-12], [1e-12, 1e-12]], [[0.0, -3.0], [-2.0, 0.5]],
                     [[5e-324, 0.0], [0.0, 0.0]], [[1.7e308, -1.7e308], [1.7e308, 1.7e308]]])
    J = np.concatenate([J, hard])
    a, b = np.empty(len(J)), np.empty(len(J))
    _both(J, a, b)
    assert np.array_equal(a, b)
