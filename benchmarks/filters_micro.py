"""Micro-benchmark of the CPU samplers on a textured ground plane receding to the horizon.

Usage: python benchmarks/filters_micro.py [--size 512] [--tex 256] [--repeat 3]

Prints, per filter, the median wall time over ``repeat`` runs and the RMSE / max
error against the affine ``reference`` (linear light, valid pixels only). The
scene is analytic (pinhole camera over the plane y = 0), its Jacobians come from
central differences of the exact ray-plane map.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fourtex.sampling.filters import sample
from fourtex.sampling.oiio_peer import OIIO_PEERS
from fourtex.sampling.texture import Texture


def brick_texture(n: int = 256, seed: int = 0) -> np.ndarray:
    """Bricks with mortar, per-brick tint and fine noise, (n, n, 3) linear."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:n, 0:n] + 0.5
    bh = n / 8
    bw = n / 4
    row = np.floor(y / bh)
    xo = x + (row % 2) * bw / 2
    col = np.floor(xo / bw)
    mortar = (np.mod(y, bh) < n / 64) | (np.mod(xo, bw) < n / 64)
    tint = rng.random((int(n / bh) + 1, int(n / bw) + 2, 3)) * 0.4 + np.array([0.5, 0.25, 0.15])
    img = tint[row.astype(int), col.astype(int) % tint.shape[1]]
    img = img * (0.8 + 0.4 * rng.random((n, n, 1)))
    img[mortar] = 0.75
    return img


def plane_scene(size: int, tex: int, *, height: float = 1.0, pitch_deg: float = 12.0,
                fov_deg: float = 60.0, uv_scale: float = 0.25):
    """s, t, J for a size x size view of the plane y=0 (texture repeats every 1/uv_scale)."""
    f = 1.0 / np.tan(np.radians(fov_deg) / 2)
    cp, sp = np.cos(np.radians(pitch_deg)), np.sin(np.radians(pitch_deg))

    def uv(X, Y):
        xn = (X + 0.5) / size * 2 - 1
        yn = 1 - (Y + 0.5) / size * 2
        d = np.stack([xn, yn, np.full_like(xn, f)], -1)
        # pitch down about the x axis
        dy = d[..., 1] * cp - d[..., 2] * sp
        dz = d[..., 1] * sp + d[..., 2] * cp
        tt = np.where(dy < 0, height / -dy, np.nan)
        px, pz = tt * d[..., 0], tt * dz
        return px * uv_scale * tex, pz * uv_scale * tex  # level-0 texels

    Y, X = np.mgrid[0:size, 0:size].astype(np.float64)
    u, v = uv(X, Y)
    e = 1e-3
    uxp, vxp = uv(X + e, Y)
    uxm, vxm = uv(X - e, Y)
    uyp, vyp = uv(X, Y + e)
    uym, vym = uv(X, Y - e)
    J = np.stack([np.stack([(uxp - uxm) / (2 * e), (uyp - uym) / (2 * e)], -1),
                  np.stack([(vxp - vxm) / (2 * e), (vyp - vym) / (2 * e)], -1)], -2)
    s = (u.ravel() + 0.5) / tex
    t = (v.ravel() + 0.5) / tex
    return s, t, J.reshape(-1, 2, 2)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--tex", type=int, default=256)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-oiio", action="store_true")
    ap.add_argument("--noise", action="store_true", help="white noise instead of bricks")
    ap.add_argument("--pitch", type=float, default=12.0, help="camera pitch, degrees down")
    args = ap.parse_args()
    img = (np.random.default_rng(1).random((args.tex, args.tex, 3)) if args.noise
           else brick_texture(args.tex))
    texture = Texture(img)
    s, t, J = plane_scene(args.size, args.tex, pitch_deg=args.pitch)
    ok = np.isfinite(s) & np.isfinite(J).all(axis=(1, 2))
    print(f"{args.size}x{args.size} render, {ok.sum()} valid pixels, texture {args.tex}^2")
    t0 = time.perf_counter()
    stats = {}
    ref = sample("reference", texture, s, t, J, stats=stats)
    print(f"reference: {time.perf_counter() - t0:.2f} s, {stats}")
    rows = [("point", {}), ("bilinear", {}), ("trilinear", {}),
            ("trilinear", {"precision": "float32"}), ("ewa", {}), ("ewa", {"precision": "float32"}),
            ("ewa", {"level_texels": 1.0}), ("ewa", {"radius": 2.5})]
    if not args.no_oiio:
        rows += [("oiio-trilinear", {}), ("oiio-aniso", {})]
    for name, opts in rows:
        fn = OIIO_PEERS.get(name)
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            out = fn(texture, s, t, J, **opts) if fn else sample(name, texture, s, t, J, **opts)
            times.append(time.perf_counter() - t0)
        err = (out - ref)[ok]
        print(f"{name:16s} {str(opts):28s} {np.median(times):8.3f} s  "
              f"RMSE {np.sqrt(np.mean(err ** 2)):.5f}  max {np.abs(err).max():.4f}")


if __name__ == "__main__":
    main()
