"""A counter-based random stream (splitmix64) for kernels that must not depend on thread count.

Each texel (or pixel) seeds its own stream from ``(seed, level, index)`` with
:func:`mix64`, so results are the same whatever the scheduling.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# splitmix64 constants (Steele, Lea & Flood 2014).
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_INV53 = 1.0 / 9007199254740992.0  # 2^-53: 53 random bits -> [0, 1)


@njit(cache=True)
def mix64(z):
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(cache=True)
def rand_below(state, n):
    """Uniform integer in [0, n) from the splitmix64 stream in state[0]."""
    state[0] += _GOLDEN
    u = (mix64(state[0]) >> _S11) * _INV53
    j = np.int64(u * n)
    if j >= n:
        j = n - 1
    return j


@njit(cache=True)
def uniform(state):
    """Uniform float in [0, 1) (53 bits) from the splitmix64 stream in state[0]."""
    state[0] += _GOLDEN
    return (mix64(state[0]) >> _S11) * _INV53
