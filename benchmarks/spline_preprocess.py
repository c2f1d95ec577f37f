"""Pre-processing time of the spline scheme against the thesis scheme's (issue 20's target: 1.5x).

One 1024² RGB texture.

Usage: python benchmarks/spline_preprocess.py [--size 1024] [--runs 5] [IMAGE]

The texture is IMAGE, or (default) the brick sample tiled to SIZE plus 1/f noise (seeded),
so that its spectrum is full like a photograph's. ``preprocess_image`` in memory (no file
I/O), one FFT thread, CPU time (``time.process_time``), the variants' runs alternating in
one process; the minimum of ``--runs`` each (the least disturbed by a shared machine) and
the ratios to the thesis scheme. Stage timings (wall) from the result's ``timings``.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from fourtex.io.images import read_image
from fourtex.preprocess.pipeline import preprocess_image

ROOT = Path(__file__).resolve().parent.parent
VARIANTS = {"thesis (defaults)": {},
            "spline (defaults: budget auto)": {"scheme": "spline"},
            "spline, budget 2.0": {"scheme": "spline", "budget": 2.0},
            "spline, every field auto": {"scheme": "spline", "gamma0": "auto", "gamma": "auto", "lod_shift": "auto"}}


def texture(size: int, path: str | None) -> np.ndarray:
    if path:
        return read_image(path).pixels
    brick = read_image(ROOT / "samples" / "textures" / "brick.png").pixels
    reps = -(-size // brick.shape[0])
    base = np.tile(brick, (reps, reps, 1))[:size, :size]
    rng = np.random.default_rng(1)
    f = np.hypot(np.fft.fftfreq(size)[:, None], np.fft.fftfreq(size)[None, :])
    f[0, 0] = 1.0
    noise = np.real(np.fft.ifft2(np.fft.fft2(rng.normal(size=(size, size))) / f))
    return np.clip(base + 0.08 * (noise / noise.std())[:, :, None], 0.0, None)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("image", nargs="?", default=None)
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--runs", type=int, default=5)
    a = ap.parse_args(argv)
    t = texture(a.size, a.image)
    for opts in VARIANTS.values():  # compile, untimed
        preprocess_image(t[:64, :64], workers=1, **opts)
    cpu = {k: [] for k in VARIANTS}
    stages = {}
    for _ in range(a.runs):
        for k, opts in VARIANTS.items():
            c0 = time.process_time()
            r = preprocess_image(t, workers=1, **opts)
            cpu[k].append(time.process_time() - c0)
            stages[k] = r.timings
    base = min(cpu["thesis (defaults)"])
    print(f"# {t.shape[1]}x{t.shape[0]}x{t.shape[2]} texture; load average {os.getloadavg()[0]:.1f} on "
          f"{os.cpu_count()} cores; CPU seconds, min of {a.runs}")
    print("| variant | CPU s | x thesis | transform | pyramid | sets (wall s) |")
    print("|---|---:|---:|---:|---:|---:|")
    for k in VARIANTS:
        st = stages[k]
        print(f"| {k} | {min(cpu[k]):.3f} | {min(cpu[k]) / base:.2f} | {st.get('transform', 0):.3f} | "
              f"{st.get('pyramid', 0):.3f} | {st.get('sets', 0):.3f} |")


if __name__ == "__main__":
    main()
