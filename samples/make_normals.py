"""Generate the Super Bump Mapping test normal maps in samples/normals/ (deterministic).

The thesis (chapter 5, appendix F/G) tests SBM on a grid, a reeded, a swirl and a flower
normal map; it shows them only as pictures, so these are our own analytic versions of the
same kinds of pattern, chosen to stress multi-vector groups (sharp creases give blocks with
a few distinct normals, curved surfaces give spread):

``grid_normal.png``
    8 x 8 square tiles (32 texels) with 45-degree bevels 6 texels wide: flat tops and four
    bevel directions, V-grooves between tiles (5 distinct normals).
``reeded_normal.png``
    Vertical reeds 16 texels wide with a circular-arc profile (tilt -50..+50 degrees across
    each reed), so neighbouring reeds meet in a sharp V.
``swirl_normal.png``
    Four spiral ridges (wavelength 16 texels) winding round the centre, fading to flat
    before the border (so that the map tiles) and toward the centre (no singularity).
``flower_normal.png``
    4 x 4 five-petalled flowers (64-texel cells): smooth petal domes with a raised centre.
``frosted_height.png`` and ``frosted_normal.png``
    A periodic fractal height field (power spectrum ~ f^-3.6, "frosted glass" as in the
    thesis's figure 167), stored as a 16-bit height map, and the normal map fourtex derives
    from that stored height with ``--height-scale 48`` (periodic central differences).

All maps are 256 x 256, 8-bit RGB, ``c = (n + 1) / 2`` with x right, y up, z out. Heights
are in level-0 texels. Run ``python samples/make_normals.py [OUT_DIR]``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from PIL import Image

from fourtex.bump.normals import encode_normals, height_to_normals

SIZE = 256
FROSTED_SCALE = 48.0  # texels of displacement per unit of stored height
FROSTED_SEED = 2008


def _normals_from_gradient(dh_du, dh_dv) -> np.ndarray:
    # y points up the image while v (rows) points down: n = (-dh/du, +dh/dv, 1).
    n = np.stack([-dh_du, dh_dv, np.ones_like(dh_du)], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def _numeric_gradient(height_fn, u, v, step=1e-4):
    """Central differences of an analytic height function at (u, v), error O(step^2)."""
    du = (height_fn(u + step, v) - height_fn(u - step, v)) / (2 * step)
    dv = (height_fn(u, v + step) - height_fn(u, v - step)) / (2 * step)
    return du, dv


def _centres():
    # Texel centres in level-0 texel units (u = column, v = row).
    c = np.arange(SIZE) + 0.5
    return np.meshgrid(c, c)


def grid() -> np.ndarray:
    cell, bevel, slope = 32.0, 6.0, 1.0  # slope tan(45 deg)
    u, v = _centres()
    a, b = np.mod(u, cell), np.mod(v, cell)
    dx, dy = np.minimum(a, cell - a), np.minimum(b, cell - b)
    on_x = (dx < bevel) & (dx <= dy)  # closer to a vertical edge: slope along u
    on_y = (dy < bevel) & ~on_x
    dh_du = np.where(on_x, np.where(a < cell / 2, slope, -slope), 0.0)
    dh_dv = np.where(on_y, np.where(b < cell / 2, slope, -slope), 0.0)
    return _normals_from_gradient(dh_du, dh_dv)


def reeded() -> np.ndarray:
    width, tilt = 16.0, np.radians(50.0)
    u, _ = _centres()
    a = (np.mod(u, width) - width / 2) / (width / 2)  # -1..1 across a reed
    theta = a * tilt
    n = np.stack([np.sin(theta), np.zeros_like(theta), np.cos(theta)], axis=-1)
    return n


def swirl() -> np.ndarray:
    arms, wavelength, amp = 4, 16.0, 2.5
    r_core, r_in, r_out = 12.0, 96.0, 124.0
    c = SIZE / 2

    def h(u, v):
        x, y = u - c, c - v
        r = np.hypot(x, y)
        phi = np.arctan2(y, x)
        t = np.clip((r_out - r) / (r_out - r_in), 0.0, 1.0) * np.clip(r / r_core, 0.0, 1.0)
        fade = t * t * (3 - 2 * t)  # smoothstep: flat outside r_out, calm at the centre
        return amp * fade * np.cos(arms * phi + 2 * np.pi * r / wavelength)

    u, v = _centres()
    return _normals_from_gradient(*_numeric_gradient(h, u, v))


def flower() -> np.ndarray:
    cell, petals, amp, centre_amp = 64.0, 5, 10.0, 3.0

    def h(u, v):
        x = np.mod(u, cell) - cell / 2
        y = cell / 2 - np.mod(v, cell)
        r = np.hypot(x, y)
        phi = np.arctan2(y, x) + np.pi / 2  # a petal points up
        radius = 26.0 * (0.45 + 0.55 * np.abs(np.cos(petals * phi / 2)))
        s = np.clip(1.0 - (r / radius) ** 2, 0.0, None)
        c = np.clip(1.0 - (r / 6.0) ** 2, 0.0, None)
        return amp * s * s + centre_amp * c * c

    u, v = _centres()
    return _normals_from_gradient(*_numeric_gradient(h, u, v))


def frosted_height() -> np.ndarray:
    """Periodic fractal noise in [0, 1], shape (SIZE, SIZE)."""
    rng = np.random.default_rng(FROSTED_SEED)
    f = np.fft.fftfreq(SIZE)
    fr = np.hypot(f[:, None], f[None, :])
    fr[0, 0] = 1.0
    amp = fr ** -1.8  # power ~ f^-3.6
    amp[0, 0] = 0.0
    spectrum = amp * (rng.standard_normal((SIZE, SIZE)) + 1j * rng.standard_normal((SIZE, SIZE)))
    h = np.fft.ifft2(spectrum).real
    return (h - h.min()) / (h.max() - h.min())


def _save_rgb8(path: Path, normals: np.ndarray) -> None:
    c = np.rint(encode_normals(normals) * 255.0).astype(np.uint8)
    Image.fromarray(c, "RGB").save(path, format="PNG", optimize=False, compress_level=9)


def _save_grey16(path: Path, values: np.ndarray) -> np.ndarray:
    q = np.rint(np.clip(values, 0.0, 1.0) * 65535.0).astype(np.uint16)
    Image.fromarray(q).save(path, format="PNG", optimize=False, compress_level=9)
    return q.astype(np.float64) / 65535.0


def main(out_dir=None) -> list[Path]:
    out = Path(out_dir) if out_dir else Path(__file__).resolve().parent / "normals"
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, fn in (("grid", grid), ("reeded", reeded), ("swirl", swirl), ("flower", flower)):
        p = out / f"{name}_normal.png"
        _save_rgb8(p, fn())
        written.append(p)
    hp = out / "frosted_height.png"
    stored = _save_grey16(hp, frosted_height())
    np_ = out / "frosted_normal.png"
    _save_rgb8(np_, height_to_normals(stored, FROSTED_SCALE))
    written += [hp, np_]
    return written


if __name__ == "__main__":
    for p in main(sys.argv[1] if len(sys.argv) > 1 else None):
        print(p, p.stat().st_size, "bytes")
