"""Benchmark: full SBM pyramid of a 1024x1024 normal map with ``--vectors auto``.

Each measurement runs in a fresh subprocess (so peak memory is that of one job): it
imports fourtex, warms the numba kernels up on an 8x8 map (loading the on-disk cache, or
compiling on the very first run), then times `fourtex.batch.jobs.sbm_job` on the test file -
read, learn every level, write the .sbm - and reports its wall and CPU time (CPU: comparable
on a loaded machine), the job's stages (read, learn, write), time per level and the
child's peak resident memory (``resource.getrusage(RUSAGE_SELF).ru_maxrss``: everything,
including numba's allocations, which tracemalloc cannot see).

The test map is an 8-bit normal map of periodic fractal noise (the frosted-glass kind of
the samples, at full size): about 1e5 distinct normals, so every block is busy.

    python benchmarks/sbm.py [--size 1024] [--vectors auto] [--jobs 1 2] [--repeat 1] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

CHILD = r"""
import json, resource, sys, time
t0 = time.perf_counter()
import numba
import numpy as np
from fourtex.batch.jobs import sbm_job
from fourtex.bump.sbm import sbm_pyramid
t_import = time.perf_counter() - t0
path, out, vectors, jobs = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
numba.set_num_threads(min(jobs, numba.config.NUMBA_NUM_THREADS))
t0 = time.perf_counter()
sbm_pyramid(np.tile([0.0, 0.0, 1.0], (8, 8, 1)) + np.random.default_rng(0).normal(0, 0.1, (8, 8, 3)))
t_warm = time.perf_counter() - t0
params = {"vectors": vectors if vectors == "auto" else int(vectors)}
t0 = time.perf_counter()
c0 = time.process_time()
row = sbm_job(path, out, params)
wall = time.perf_counter() - t0
cpu = time.process_time() - c0
peak_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"import_s": t_import, "warmup_s": t_warm, "wall_s": wall, "cpu_s": cpu,
                  "stages": row.get("timings"), "peak_rss_mib": peak_kib / 1024,
                  "status": row["status"], "error": row["error"], "levels": row.get("level_stats"),
                  "file_bytes": __import__("os").path.getsize(out) if row["status"] == "ok" else None}))
"""


def make_map(path: str, size: int) -> None:
    import numpy as np
    from PIL import Image

    from fourtex.bump.normals import encode_normals, height_to_normals

    rng = np.random.default_rng(2008)
    f = np.fft.fftfreq(size)
    fr = np.hypot(f[:, None], f[None, :])
    fr[0, 0] = 1.0
    amp = fr ** -1.8
    amp[0, 0] = 0.0
    h = np.fft.ifft2(amp * (rng.standard_normal((size, size)) + 1j * rng.standard_normal((size, size)))).real
    h = (h - h.min()) / (h.max() - h.min())
    n = height_to_normals(h, 48.0 * size / 256)  # the samples' slopes at this size
    Image.fromarray(np.rint(encode_normals(n) * 255).astype(np.uint8), "RGB").save(path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--vectors", default="auto")
    ap.add_argument("--jobs", type=int, nargs="+", default=[os.cpu_count() or 1])
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--json", default=None, help="also write the figures here")
    args = ap.parse_args(argv)
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        src = os.path.join(tmp, f"noise{args.size}_normal.png")
        t0 = time.perf_counter()
        make_map(src, args.size)
        print(f"test map: {args.size}x{args.size} 8-bit normal map ({time.perf_counter() - t0:.1f} s to make), "
              f"vectors={args.vectors}, cpu_count={os.cpu_count()}, load avg {os.getloadavg()[0]:.2f}")
        for jobs in args.jobs:
            for rep in range(args.repeat):
                out = os.path.join(tmp, "out.sbm")
                p = subprocess.run([sys.executable, "-c", CHILD, src, out, str(args.vectors), str(jobs)],
                                   capture_output=True, text=True, check=False)
                if p.returncode != 0:
                    print(p.stderr, file=sys.stderr)
                    return 1
                r = json.loads(p.stdout.strip().splitlines()[-1])
                r.update({"jobs": jobs, "repeat": rep, "size": args.size, "vectors": args.vectors})
                results.append(r)
                if r["status"] != "ok":
                    print(f"job failed: {r['error']}", file=sys.stderr)
                    return 1
                st = r["stages"] or {}
                print(f"\njobs={jobs} run {rep + 1}: wall {r['wall_s']:.2f} s (read + all levels + write), "
                      f"CPU {r['cpu_s']:.2f} s, peak RSS {r['peak_rss_mib']:.0f} MiB, "
                      f"file {r['file_bytes'] / 2**20:.1f} MiB, import {r['import_s']:.2f} s, "
                      f"kernel warm-up {r['warmup_s']:.2f} s (neither in the wall); load avg {os.getloadavg()[0]:.2f}")
                print("  stages (wall): " + ", ".join(f"{k} {v:.3f} s" for k, v in st.items()))
                print(f"  {'level':>5} {'size':>11} {'k':>3} {'seconds':>8} {'cycles mean':>11} {'max':>4} "
                      f"{'capped':>6}")
                for s in r["levels"]:
                    print(f"  {s['level']:>5} {s['width']:>5}x{s['height']:<5} {s['k']:>3} {s['seconds']:>8.3f} "
                          f"{s['cycles_mean']:>11.1f} {s['cycles_max']:>4} {s['capped']:>6}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
