"""Thin-lens geometry: the circle of confusion of a depth, and the ray through a lens point.

The camera of :mod:`fourtex.preview.geometry` becomes a thin lens of diameter ``a``
(``aperture``, scene units) centred on the camera position, in the plane spanned by
``right`` and ``up``, focused at view depth ``z_f`` (``focus_distance``). The pinhole
ray through screen point ``(X, Y)`` has the unnormalised direction ``d(X, Y)`` whose
``forward`` component is 1, so it reaches view depth ``z`` at ray parameter ``z``; its
point on the plane of focus is ``F = o + z_f d``. A lens ray from the lens point
``o + L`` (``L = lx right + ly up``, ``|L| <= a/2``) to ``F`` has the direction

    d_L = d(X, Y) - L / z_f,

again with forward component 1 (ray parameter = view depth) and with the same screen
derivatives ``dd/dX``, ``dd/dY`` as the pinhole ray (``L`` is fixed per lens sample),
which is what gives every lens ray its own exact texture footprint.

Circle of confusion. A point at depth ``z`` seen through the lens rim is displaced on
screen by ``|L| |1/z - 1/z_f| / p`` pixels (``p = 2 tan(fov/2) / H``), so its image
is a disk of diameter, in pixels,

    c(z) = a |1/z_f - 1/z| (H/2) / tan(fov/2)     (docs/design.md §11).

It is the thin lens's exact blur ``C = a |v - p'| / p'`` (sensor at ``v``, the point's
image at ``p'``, ``1/f = 1/u + 1/v``) over the pixel pitch ``2 v tan(fov/2) / H``; the
thesis writes ``a |v - p'| / v``, equal to first order in the defocus. The signed
version ``c_s(z) = a (1/z_f - 1/z) (H/2) / tan(fov/2)`` is negative in front of the
plane of focus and positive behind it, and ``|c_s(z1) - c_s(z2)|`` is the parallax
between two depths across the whole lens.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fourtex.preview.geometry import Camera

__all__ = ["Lens", "FOCUS_EPS", "thin_lens_coc", "concentric_disk"]

#: Circles of confusion below this many pixels are "in focus" exactly: the rounding of
#: ``1/z - 1/z_f`` for a surface on the plane of focus (relative 1e-16) times any
#: sensible aperture and resolution stays far below it, so such a surface is left
#: untouched, bit for bit.
FOCUS_EPS = 1e-6


@dataclass(frozen=True)
class Lens:
    """A thin lens in front of a :class:`~fourtex.preview.geometry.Camera`.

    Attributes
    ----------
    aperture : float
        Lens diameter ``a`` in scene units (> 0).
    focus_distance : float
        View depth ``z_f`` of the plane of focus (> 0).
    scale : float
        ``(H/2) / tan(fov/2)``: pixels per unit of ``tan`` of the view angle (``1 / p``).
    """

    aperture: float
    focus_distance: float
    scale: float

    @classmethod
    def for_camera(cls, camera: Camera, aperture: float, focus_distance: float) -> Lens:
        """The lens of ``camera`` (ValueError for a non-positive aperture or focus)."""
        a, zf = float(aperture), float(focus_distance)
        if not (a > 0 and math.isfinite(a)):
            raise ValueError(f"aperture must be positive and finite, got {aperture!r}")
        if not (zf > 0 and math.isfinite(zf)):
            raise ValueError(f"focus_distance must be positive and finite, got {focus_distance!r}")
        return cls(a, zf, 1.0 / camera.pixel_scale)

    def signed_coc(self, z) -> np.ndarray:
        """``c_s(z)`` in pixels: negative in front of the plane of focus, positive behind.

        ``z = +inf`` (the background, the horizon) gives ``a / z_f * scale``. Depths
        must be positive (a surface behind the camera is never hit).
        """
        z = np.asarray(z, dtype=np.float64)
        with np.errstate(divide="ignore"):
            return self.aperture * (1.0 / self.focus_distance - 1.0 / z) * self.scale

    def coc(self, z) -> np.ndarray:
        """The circle of confusion ``c(z) = |c_s(z)|`` in pixels (diameter)."""
        return np.abs(self.signed_coc(z))

    @property
    def coc_infinity(self) -> float:
        """``c(+inf)``: the largest blur behind the plane of focus."""
        return self.aperture / self.focus_distance * self.scale

    def lens_point(self, u, v, camera: Camera) -> np.ndarray:
        """World offsets ``L (..., 3)`` of lens points given in lens-disk coordinates.

        ``(u, v)`` in the unit disk (``u`` along ``right``, ``v`` along ``up``) are scaled
        by the lens radius ``a / 2``.
        """
        r = 0.5 * self.aperture
        u = np.asarray(u, dtype=np.float64)[..., None]
        v = np.asarray(v, dtype=np.float64)[..., None]
        return r * (u * camera.right + v * camera.up)

    def ray(self, camera: Camera, X, Y, L) -> tuple[np.ndarray, np.ndarray]:
        """Origins and directions ``(N, 3)`` of lens rays through screen points ``(X, Y)``.

        ``L (N, 3)``: lens-point offsets (:meth:`lens_point`). The direction is
        ``d(X, Y) - L / z_f``: forward component 1, so the ray parameter is the view depth.
        """
        L = np.asarray(L, dtype=np.float64)
        d = camera.directions(X, Y) - L / self.focus_distance
        return camera.position + L, d


def thin_lens_coc(z, *, aperture, focal_length, focus_distance, sensor_height, height):
    """The circle of confusion of a physical thin lens, in pixels, from ``1/f = 1/u + 1/v``.

    A point at distance ``z`` images at ``p = 1 / (1/f - 1/z)``; the sensor sits where the
    plane of focus images, ``v = 1 / (1/f - 1/z_f)``; the rim rays converging at ``p``
    spread over ``C = a |v - p| / p`` on the sensor, whose pixel pitch is
    ``sensor_height / height``. A cross-check of :meth:`Lens.coc` (the camera with
    ``tan(fov/2) = sensor_height / (2 v)``).
    """
    z = np.asarray(z, dtype=np.float64)
    f = float(focal_length)
    v = 1.0 / (1.0 / f - 1.0 / float(focus_distance))
    p = 1.0 / (1.0 / f - 1.0 / z)
    C = float(aperture) * np.abs(v - p) / p
    return C / (float(sensor_height) / float(height))


def concentric_disk(u, v) -> tuple[np.ndarray, np.ndarray]:
    """Shirley and Chiu's concentric map of the square ``[0, 1)^2`` onto the unit disk.

    Area preserving and continuous, it keeps the strata of a stratified square as
    compact cells of the disk (a polar map would stretch them into slivers).
    """
    a = 2.0 * np.asarray(u, dtype=np.float64) - 1.0
    b = 2.0 * np.asarray(v, dtype=np.float64) - 1.0
    big = np.abs(a) > np.abs(b)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(big, a, b)
        theta = np.where(big, (math.pi / 4) * (b / a), (math.pi / 2) - (math.pi / 4) * (a / b))
    zero = (a == 0) & (b == 0)
    r = np.where(zero, 0.0, r)
    theta = np.where(zero, 0.0, theta)
    return r * np.cos(theta), r * np.sin(theta)
