#!/usr/bin/env python3
"""Batch throughput of ``fourtex preprocess`` against OpenImageIO's ``maketx`` (same wheel).

What a CI job sees: a folder of 32 RGB 1024x1024 textures. Median wall time of

    fourtex preprocess DIR -o OUT --jobs 2          (defaults)
    maketx IN -o OUT.tx                            (defaults), two at a time

with the two alternating run by run, printed with their ratio (target <= 2.0, aim 1.25);
the same for a small batch of the first 8 textures, where worker start-up weighs most
(target <= 1.5); then ``--executor dask`` on a Dask LocalCluster (127.0.0.1, 2 worker
processes of 1 thread) against the process pool on the large batch: its first run
(workers import fourtex) and warm runs, as seconds per texture over the pool (target
<= 10%). Then, for one 1024x1024 texture: ``--dft direct`` versus ``fft`` time and their
largest coefficient difference; the single-texture wall time split into start-up,
read, transform, pyramid, sets and writing; and the peak memory of a 4096x4096
RGB texture (target below 3 GiB). maketx is the OpenImageIO wheel's (beside this
Python) or the first on PATH (Debian: openimageio-tools).

Usage: python benchmarks/preprocess_vs_maketx.py [--runs 3] [--count 32] [--small 8] [--size 1024] [--no-dask]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def tool(name: str) -> str:
    p = BIN / name
    return str(p) if p.exists() else (shutil.which(name) or name)


def make_textures(folder: Path, count: int, size: int) -> list[Path]:
    """Realistic-statistics textures: the bundled samples, tiled/rotated/tinted to size,
    plus seeded 1/f noise; deterministic."""
    from fourtex.io.images import read_image, write_image

    samples = sorted((ROOT / "samples" / "textures").glob("*.png"))
    rng = np.random.default_rng(2008)
    paths = []
    f = np.fft.fftfreq(size)
    radius = np.hypot(f[:, None], f[None, :])
    radius[0, 0] = 1.0
    for i in range(count):
        if i % 4 == 3 or not samples:
            noise = [np.fft.ifft2(np.fft.fft2(rng.standard_normal((size, size))) / radius ** 1.1).real
                     for _ in range(3)]
            img = np.stack(noise, -1)
            img = (img - img.min()) / (img.max() - img.min())
        else:
            src = read_image(samples[i % len(samples)]).pixels
            if src.shape[2] == 1:
                src = np.repeat(src, 3, axis=2)
            reps = (-(-size // src.shape[0]), -(-size // src.shape[1]), 1)
            img = np.tile(np.rot90(src, i % 4), reps)[:size, :size, :3]
            img = img * rng.uniform(0.6, 1.0, 3)
        p = folder / f"tex{i:02d}.png"
        write_image(p, img)
        paths.append(p)
    return paths


def time_fourtex(src, out: Path, *extra) -> float:
    shutil.rmtree(out, ignore_errors=True)
    srcs = [str(p) for p in src] if isinstance(src, list) else [str(src)]
    t0 = time.perf_counter()
    subprocess.run([tool("fourtex"), "preprocess", *srcs, "-o", str(out), "--jobs", "2", "-q", *extra], check=True)
    return time.perf_counter() - t0


def compare_batch(label: str, src, paths: list, work: Path, runs: int, target: float) -> float:
    """Median wall times of fourtex and maketx on one batch, alternating; returns fourtex's median."""
    ft, mk = [], []
    for r in range(runs):
        ft.append(time_fourtex(src, work / "out"))
        mk.append(time_maketx(paths, work / "tx"))
        print(f"  {label} run {r + 1}: fourtex {ft[-1]:.2f} s, maketx {mk[-1]:.2f} s")
    mf, mm = statistics.median(ft), statistics.median(mk)
    n = len(paths)
    print(f"{label}: median wall time: fourtex preprocess --jobs 2 {mf:.2f} s ({n / mf:.1f} tex/s), "
          f"maketx x2 {mm:.2f} s ({n / mm:.1f} tex/s); ratio fourtex/maketx = {mf / mm:.2f} (target <= {target})")
    return mf


def dask_overhead(src: Path, count: int, work: Path, runs: int, pool_median: float) -> None:
    """--executor dask on a LocalCluster against the process pool (same batch)."""
    try:
        from distributed import LocalCluster
    except ImportError:
        print("dask: not installed (pip install 'fourtex[dask]'); skipped")
        return
    import logging

    logging.getLogger("distributed").setLevel(logging.ERROR)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        addr = cluster.scheduler_address
        cold = time_fourtex(src, work / "dask", "--executor", "dask", "--scheduler", addr)
        warm = [time_fourtex(src, work / "dask", "--executor", "dask", "--scheduler", addr) for _ in range(runs)]
    mw = statistics.median(warm)
    for label, t in (("first run (workers import fourtex)", cold), ("warm workers, median", mw)):
        print(f"dask LocalCluster {label}: {t:.2f} s, {(t - pool_median) / count * 1000:+.0f} ms per texture "
              f"over the process pool ({100 * (t / pool_median - 1):+.1f}%, target <= +10%)")


def time_maketx(paths: list[Path], out: Path) -> float:
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    mk = tool("maketx")

    def one(p):
        subprocess.run([mk, str(p), "-o", str(out / (p.stem + ".tx"))], check=True, capture_output=True)

    t0 = time.perf_counter()
    with ThreadPoolExecutor(2) as pool:
        list(pool.map(one, paths))
    return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--count", type=int, default=32)
    ap.add_argument("--small", type=int, default=8, help="size of the small batch (0: skip)")
    ap.add_argument("--no-dask", action="store_true", help="skip the Dask LocalCluster comparison")
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--big", type=int, default=4096, help="size of the peak-memory texture (0: skip)")
    ap.add_argument("--skip-direct", action="store_true")
    args = ap.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="fourtex-bench-"))
    try:
        src = work / "textures"
        src.mkdir()
        paths = make_textures(src, args.count, args.size)
        print(f"# batch: {args.count} RGB {args.size}x{args.size} PNG textures, {os.cpu_count()} cores")
        # warm-up: numba caches, page cache
        time_fourtex(src, work / "warm")
        time_maketx(paths[:2], work / "warm_tx")
        mf = compare_batch(f"{args.count} textures", src, paths, work, args.runs, 2.0)
        if args.small and args.small < args.count:
            compare_batch(f"{args.small} textures", paths[:args.small], paths[:args.small], work, args.runs, 1.5)
        if not args.no_dask:
            dask_overhead(src, args.count, work, args.runs, mf)

        # single texture: stages
        one = paths[0]
        rep = work / "one.json"
        t0 = time.perf_counter()
        subprocess.run([tool("fourtex"), "preprocess", str(one), "-o", str(work / "one"), "--jobs", "1", "-q",
                        "--report", str(rep)], check=True)
        wall = time.perf_counter() - t0
        row = json.loads(rep.read_text())["textures"][0]
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import fourtex.cli.main, fourtex.preprocess.pipeline, fourtex.formats.bundle"], check=True)
        startup = time.perf_counter() - t0
        tm = row["timings"]
        print(f"single {args.size}x{args.size} texture, wall {wall:.3f} s: start-up (imports) {startup:.3f} s, "
              + ", ".join(f"{k} {v:.3f} s" for k, v in tm.items())
              + f", other {wall - startup - sum(tm.values()):.3f} s")

        # direct versus fft
        if not args.skip_direct:
            from fourtex.io.images import read_image
            from fourtex.preprocess.spectrum import dft2

            img = read_image(one).pixels
            t0 = time.perf_counter()
            a = dft2(img, method="fft")
            t_fft = time.perf_counter() - t0
            t0 = time.perf_counter()
            b = dft2(img, method="direct")
            t_dir = time.perf_counter() - t0
            diff = float(np.max(np.abs(a - b)))
            print(f"--dft direct {t_dir:.2f} s vs fft {t_fft:.4f} s ({t_dir / t_fft:.0f}x); largest coefficient "
                  f"difference {diff:.3e} (relative to max |F| {diff / np.max(np.abs(a)):.2e})")

        if args.big:
            from fourtex.io.images import write_image

            big = work / "big.exr"
            rng = np.random.default_rng(1)
            write_image(big, rng.random((args.big, args.big, 3)).astype(np.float32))
            code = ("import resource, subprocess, sys; subprocess.run(sys.argv[1:], check=True); "
                    "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
            t0 = time.perf_counter()
            res = subprocess.run([sys.executable, "-c", code, tool("fourtex"), "preprocess", str(big), "-o",
                                  str(work / "big"), "--jobs", "1", "-q"], check=True, capture_output=True, text=True)
            peak_kib = int(res.stdout.strip().splitlines()[-1])
            print(f"peak memory of a {args.big}x{args.big} RGB float texture: {peak_kib / 2**20:.2f} GiB "
                  f"(target < 3 GiB), wall {time.perf_counter() - t0:.1f} s")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
