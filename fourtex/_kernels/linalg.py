"""Closed-form 2x2 linear algebra for the kernels: an error-free product, the SVD and a symmetric eigen-
decomposition."""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, inline="always")
def two_product(a, b):
    """Exact ``a*b = p + e`` (Dekker, Veltkamp split 2**27 + 1); |a|, |b| <= 1."""
    p = a * b
    ca = 134217729.0 * a
    ah = ca - (ca - a)
    al = a - ah
    cb = 134217729.0 * b
    bh = cb - (cb - b)
    bl = b - bh
    e = ((ah * bh - p) + ah * bl + al * bh) + al * bl
    return p, e


@njit(cache=True, inline="always")
def _unit_scale(amax, a, b, c, d):
    """``(ex, a, b, c, d)``: the entries times ``2**-ex``, ``ex`` the exponent of ``amax > 0`` (entries <= 1)."""
    ex = math.frexp(amax)[1]
    if -1000 < ex < 1000:
        k = math.ldexp(1.0, -ex)  # exact power of two: scaling loses nothing
        a *= k
        b *= k
        c *= k
        d *= k
    else:  # 2**-ex itself would over/underflow
        a = math.ldexp(a, -ex)
        b = math.ldexp(b, -ex)
        c = math.ldexp(c, -ex)
        d = math.ldexp(d, -ex)
    return ex, a, b, c, d


@njit(cache=True)
def svd2(a, b, c, d):
    """Closed-form SVD of the finite 2x2 matrix ``M = [[a, b], [c, d]]``.

    Returns ``(l1, l2, e1x, e1y, v1x, v1y, sgn)``: singular values
    ``l1 >= l2 >= 0``, the unit left singular vector ``e1`` (``e2 = (-e1y, e1x)``),
    the unit right singular vector ``v1`` (``v2 = sgn * (-v1y, v1x)``) and ``sgn``
    the sign of the determinant (+1 for 0), so that ``M v1 = l1 e1`` and
    ``M v2 = l2 e2``. ``e1`` is defined up to sign; a zero matrix gives
    ``e1 = v1 = (1, 0)``.

    Blinn's split ``M = Q Rot(a2) + R Refl(a1) = Rot(phi) diag(Q + R, Q - R) Rot(th)``,
    ``phi = (a1 + a2)/2``, evaluated after scaling by an exact power of two (no
    overflow or underflow) and with half-angle formulas instead of trigonometric
    calls; ``l2 = |det| / l1`` with the determinant from error-free products, so a
    tiny minor axis keeps its relative accuracy next to a huge major axis.
    """
    amax = max(max(abs(a), abs(b)), max(abs(c), abs(d)))
    if amax == 0.0:
        return 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0
    ex, a, b, c, d = _unit_scale(amax, a, b, c, d)
    E = 0.5 * (a + d)
    F = 0.5 * (a - d)
    G = 0.5 * (c + b)
    H = 0.5 * (c - b)
    # Entries are <= 1 now: plain sqrt cannot overflow (and is much faster than hypot).
    Q = math.sqrt(E * E + H * H)
    R = math.sqrt(F * F + G * G)
    # (cos, sin) of a1 = atan2(G, F) and a2 = atan2(H, E); angle 0 when undefined.
    c1, s1 = (F / R, G / R) if R > 0.0 else (1.0, 0.0)
    c2, s2 = (E / Q, H / Q) if Q > 0.0 else (1.0, 0.0)
    cs = c1 * c2 - s1 * s2  # cos(a1 + a2)
    ss = s1 * c2 + c1 * s2  # sin(a1 + a2)
    # Half angle, from whichever of cos/sin is better conditioned.
    if cs >= 0.0:
        ex1 = math.sqrt(0.5 * (1.0 + cs))
        ey1 = 0.5 * ss / ex1
    else:
        ey1 = math.sqrt(0.5 * (1.0 - cs))
        ex1 = 0.5 * ss / ey1
    nrm = math.sqrt(ex1 * ex1 + ey1 * ey1)
    ex1 /= nrm
    ey1 /= nrm
    l1 = Q + R
    vx = (a * ex1 + c * ey1) / l1  # v1 = M^T e1 / l1
    vy = (b * ex1 + d * ey1) / l1
    nrm = math.sqrt(vx * vx + vy * vy)
    vx /= nrm
    vy /= nrm
    p, ep = two_product(a, d)
    q, eq = two_product(b, c)
    det = (p - q) + (ep - eq)
    l2 = min(abs(det) / l1, l1)
    sgn = -1.0 if det < 0.0 else 1.0
    return math.ldexp(l1, ex), math.ldexp(l2, ex), ex1, ey1, vx, vy, sgn


@njit(cache=True, inline="always")
def major_axis(a, b, c, d):
    """``svd2(a, b, c, d)[0]`` alone: the same operations, so the same bits, for half the work.

    For kernels that need only the level of detail (trilinear's ``log2(l1)``):
    no singular vectors and no error-free determinant.
    """
    amax = max(max(abs(a), abs(b)), max(abs(c), abs(d)))
    if amax == 0.0:
        return 0.0
    ex, a, b, c, d = _unit_scale(amax, a, b, c, d)
    E = 0.5 * (a + d)
    F = 0.5 * (a - d)
    G = 0.5 * (c + b)
    H = 0.5 * (c - b)
    return math.ldexp(math.sqrt(E * E + H * H) + math.sqrt(F * F + G * G), ex)


@njit(cache=True)
def sym_eig(p, q, r):
    """Eigen-decomposition of [[p, q], [q, r]]: (lam1 >= lam2, unit vector of lam1)."""
    m = 0.5 * (p + r)
    d = math.hypot(0.5 * (p - r), q)
    lam1 = m + d
    lam2 = m - d
    # Eigenvector of lam1: the better conditioned of (lam1 - r, q) and (q, lam1 - p).
    ax, ay = lam1 - r, q
    bx, by = q, lam1 - p
    na = math.hypot(ax, ay)
    nb = math.hypot(bx, by)
    if na >= nb:
        if na > 0:
            return lam1, lam2, ax / na, ay / na
    elif nb > 0:
        return lam1, lam2, bx / nb, by / nb
    return lam1, lam2, 1.0, 0.0
