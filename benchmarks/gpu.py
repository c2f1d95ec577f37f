"""GL filters (gl-trilinear, gl-aniso, gl-fourier) beside the CPU filters on the same scene and pixels.

Usage: python benchmarks/gpu.py [--scene PATH] [--sizes 512,1024] [--runs 3]

For each square frame size the scene is traced once; every row filters the same
lookups ``(s, t, J)``. GL rows report, as medians of ``runs`` timed runs:

* ``frame``: the full-screen deferred pass, drawn and finished (``glFinish``),
* ``upload``: writing the G-buffer (Jacobian, texel, fraction) of that frame,
* ``readback``: reading the filtered lookups back,

and, once, ``textures``: uploading the bundle's (or box pyramid's) textures.
Shader compilation and in-memory pre-processing are untimed warm-up. CPU rows
(trilinear, EWA, fourier at the same n) report their filtering time over the same
lookups. ``ratio`` is CPU seconds / GL frame seconds of the matching row. The GL
renderer string is printed first: on llvmpipe (software) the figures show the
shaders' cost structure; run the same script on a machine with a GPU for absolute
GPU figures. gl-aniso on llvmpipe draws each lookup as a 4x4 block of fragments
(fourtex.gpu.filters.aniso_block), 16 times the fragments of the other rows.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from fourtex.gpu.context import gl_info
from fourtex.gpu.filters import aniso_block
from fourtex.preview.pipeline import trace_scene
from fourtex.preview.scene import load_scene
from fourtex.sampling.filters import get_filter

HERE = Path(__file__).resolve().parent
SLOPE = HERE.parent / "samples" / "scenes" / "slope.toml"
N_SWEEP = (8, 64, 256)


def rows():
    """(label, GL filter, CPU filter, options) in print order."""
    out = [("trilinear", "gl-trilinear", "trilinear", {}), ("aniso / ewa", "gl-aniso", "ewa", {})]
    out += [(f"fourier n={n}", "gl-fourier", "fourier", {"frequencies": n}) for n in N_SWEEP]
    return out


def time_gl(fn, tex, s, t, J, opts, runs):
    fn(tex, s[:64], t[:64], J[:64], **opts)  # compile, upload the textures
    first = {}
    fn(tex, s, t, J, timings=first, **opts)
    runs_t = []
    for _ in range(runs):
        tm = {}
        fn(tex, s, t, J, timings=tm, **opts)
        runs_t.append(tm)
    med = {k: float(np.median([r[k] for r in runs_t])) for k in ("draw", "upload", "readback")}
    return med


def time_cpu(fn, tex, s, t, J, opts, runs):
    fn(tex, s[:64], t[:64], J[:64], **opts)  # numba compilation, pre-processing
    secs = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn(tex, s, t, J, **opts)
        secs.append(time.perf_counter() - t0)
    return float(np.median(secs))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", type=Path, default=SLOPE)
    ap.add_argument("--sizes", default="512,1024", help="comma-separated square frame sizes")
    ap.add_argument("--runs", type=int, default=3)
    a = ap.parse_args(argv)
    info = gl_info()
    print(f"GL renderer: {info.renderer}; {info.version}; max anisotropy {info.max_anisotropy:g}; "
          f"gl-aniso block {aniso_block()}x{aniso_block()}; {os.cpu_count()} cpus")
    for size in (int(x) for x in a.sizes.split(",")):
        tr = trace_scene(load_scene(a.scene, size=(size, size)))
        lk = tr.lookups[0]
        tex, s, t, J = lk.texture, lk.s, lk.t, lk.J
        tex.box_levels()  # the CPU box pyramid is built once, outside every timing
        print()
        print(f"{a.scene.name} at {size}x{size}: {len(lk)} lookups, median of {a.runs} runs")
        print()
        print("| row | GL frame s | GL upload s | GL read-back s | GL textures s | CPU s | CPU / GL frame |")
        print("|---|---:|---:|---:|---:|---:|---:|")
        for label, gl_name, cpu_name, opts in rows():
            gfn, cfn = get_filter(gl_name), get_filter(cpu_name)
            tex.forget("gl")  # measure the texture upload of this row
            tt = {}
            gfn(tex, s[:16], t[:16], J[:16], timings=tt, **opts)
            g = time_gl(gfn, tex, s, t, J, opts, a.runs)
            c = time_cpu(cfn, tex, s, t, J, opts, a.runs)
            print(f"| {label} | {g['draw']:.4f} | {g['upload']:.4f} | {g['readback']:.4f} | "
                  f"{tt.get('texture_upload', 0.0):.4f} | {c:.4f} | {c / g['draw']:.3g} |")


if __name__ == "__main__":
    main()
