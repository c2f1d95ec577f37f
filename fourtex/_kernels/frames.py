"""Tangent frames of unit directions, shared by SBM learning (covariances) and shading (lobe axes)."""

from __future__ import annotations

from numba import njit


@njit(cache=True, inline="always")
def frame(dx, dy, dz):
    """Orthonormal tangent basis ``(t, b)`` of a unit direction ``d`` (Duff et al. 2017).

    ``t, b, d`` is right-handed; for ``d = (0, 0, 1)`` it is ``(1, 0, 0), (0, 1, 0)``. The
    basis is continuous over every direction except the ``z = 0`` seam (where the sign
    flips), which tangent-space normals (``z > 0``) do not reach. SBM files store group
    covariances in this basis.

    Returns
    -------
    tx, ty, tz, bx, by, bz : float
    """
    sign = 1.0 if dz >= 0.0 else -1.0
    a = -1.0 / (sign + dz)
    b = dx * dy * a
    return 1.0 + sign * dx * dx * a, sign * b, -sign * dx, b, sign + dy * dy * a, -dy


@njit(cache=True, inline="always")
def to_world(x, y, z, t, b, n):
    """Tangent-space vector (x, y, z) in world space: ``x t + y b + z n`` for the tangent
    frame ``t, b, n`` (3-tuples of floats)."""
    return (x * t[0] + y * b[0] + z * n[0],
            x * t[1] + y * b[1] + z * n[1],
            x * t[2] + y * b[2] + z * n[2])
