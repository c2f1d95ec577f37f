#!/usr/bin/env python3
"""Batch throughput and bundle size of ``fourtex preprocess`` against OpenImageIO's ``maketx`` (same wheel).

What a CI job sees: a folder of 32 RGB 1024x1024 textures. Median wall time of

    fourtex preprocess DIR -o OUT --jobs 2          (defaults: threads, --storage auto)
    maketx IN -o OUT.tx                            (defaults), two at a time

with the two alternating run by run, each with the CPU time it used (its processes'), and
their ratios (targets: <= 1.25 for 32 textures, <= 1.5 for 8); the same for the first 8
textures, where start-up weighs most, and for a held-out set of 8 real photographs
(scikit-image's sample photographs, when ``pip install scikit-image`` put them there).
Then the bytes: bundles against ``.tx`` files of the same sources (target <= 2x for 8-bit
sources with the default storage), and per photograph the largest error, in 8-bit code
values, of a reconstruction at any level with every frequency under each ``--storage``
(the bound of docs/formats.md: < 0.5 for ``auto``). Then ``--executor dask`` on a Dask
LocalCluster (127.0.0.1, 2 worker processes of 1 thread) against the local executor on
the large batch: its first run (workers import fourtex) and warm runs, as seconds per
texture over the local executor (target <= +10%); ``--executor processes`` likewise.
Then, for one 1024x1024 texture: the wall time split into start-up, read, transform,
pyramid, sets and write (targets: sets <= 0.05 s, write <= 0.08 s); ``--dft direct``
versus ``fft``; and the peak memory of a 4096x4096 RGB texture (target below 3 GiB).
The machine's load average is printed first and last: the machine may be shared.
maketx is the OpenImageIO wheel's (beside this Python) or the first on PATH.

Usage: python benchmarks/preprocess_vs_maketx.py [--runs 3] [--count 32] [--small 8] [--size 1024] [--no-dask]
       [--no-photos] [--big 4096] [--skip-direct] [--preprocess-args '--scheme thesis']
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shlex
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
#: The held-out real photographs (scikit-image's sample data, 8-bit RGB).
PHOTOS = ("astronaut", "coffee", "chelsea", "rocket", "hubble_deep_field", "retina", "immunohistochemistry",
          "camera")


def tool(name: str) -> str:
    p = BIN / name
    return str(p) if p.exists() else (shutil.which(name) or name)


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} on {os.cpu_count()} cores"


#: The issue's quiet machine: maketx, two at a time, on the 32 textures (issue 21's figures), and so
#: about one maketx run on one of them.
ISSUE_MAKETX_32 = 3.06
ISSUE_MAKETX_ONE = ISSUE_MAKETX_32 / 16


def cpu_ticks() -> tuple[int, int] | None:
    """(steal, total) jiffies of all CPUs since boot (Linux), or None."""
    try:
        fields = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except (OSError, ValueError):
        return None
    return (fields[7] if len(fields) > 7 else 0), sum(fields)


def steal_since(start) -> str:
    """The share of CPU time the hypervisor took from this guest since ``start`` (cpu_ticks())."""
    now = cpu_ticks()
    if start is None or now is None or now[1] == start[1]:
        return "steal unknown"
    return f"steal {100 * (now[0] - start[0]) / (now[1] - start[1]):.1f}% of CPU time"


def children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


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


def copy_photos(folder: Path) -> list[Path]:
    """The held-out photographs as 8-bit RGB PNG files (their codes as they are), or [] without scikit-image."""
    try:
        from skimage import data  # deferred: scikit-image is the benchmark's optional extra
    except ImportError:
        return []
    import OpenImageIO as oiio

    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for name in PHOTOS:
        try:
            img = np.asarray(getattr(data, name)())
        except Exception as e:  # noqa: BLE001 - a photograph this scikit-image does not ship is left out
            print(f"photographs: {name} not available ({type(e).__name__}); left out")
            continue
        if img.ndim == 2:
            img = np.repeat(img[:, :, None], 3, axis=2)
        img = np.ascontiguousarray(img[:, :, :3], np.uint8)
        p = folder / f"{name}.png"
        o = oiio.ImageOutput.create(str(p))
        o.open(str(p), oiio.ImageSpec(img.shape[1], img.shape[0], 3, "uint8"))
        o.write_image(img)
        o.close()
        out.append(p)
    return out


def time_fourtex(src, out: Path, *extra) -> tuple[float, float]:
    """Wall and CPU seconds of one ``fourtex preprocess`` run."""
    shutil.rmtree(out, ignore_errors=True)
    srcs = [str(p) for p in src] if isinstance(src, list) else [str(src)]
    c0, t0 = children_cpu(), time.perf_counter()
    subprocess.run([tool("fourtex"), "preprocess", *srcs, "-o", str(out), "--jobs", "2", "-q", *extra], check=True)
    return time.perf_counter() - t0, children_cpu() - c0


def time_maketx(paths: list[Path], out: Path) -> tuple[float, float]:
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    mk = tool("maketx")

    def one(p):
        subprocess.run([mk, str(p), "-o", str(out / (p.stem + ".tx"))], check=True, capture_output=True)

    c0, t0 = children_cpu(), time.perf_counter()
    with ThreadPoolExecutor(2) as pool:
        list(pool.map(one, paths))
    return time.perf_counter() - t0, children_cpu() - c0


def tree_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def compare_batch(label: str, src, paths: list, work: Path, runs: int, target: float, extra=()) -> float:
    """Median wall (and CPU) times of fourtex and maketx on one batch, alternating; fourtex's median wall.

    ``extra``: more ``fourtex preprocess`` arguments (``--preprocess-args``, e.g. ``--scheme thesis``).
    """
    ft, mk = [], []
    for r in range(runs):
        ft.append(time_fourtex(src, work / "out", *extra))
        mk.append(time_maketx(paths, work / "tx"))
        print(f"  {label} run {r + 1}: fourtex {ft[-1][0]:.2f} s (cpu {ft[-1][1]:.2f}), "
              f"maketx {mk[-1][0]:.2f} s (cpu {mk[-1][1]:.2f})")
    mf, mm = statistics.median(w for w, _ in ft), statistics.median(w for w, _ in mk)
    cf, cm = statistics.median(c for _, c in ft), statistics.median(c for _, c in mk)
    n = len(paths)
    print(f"{label}: median wall time: fourtex preprocess --jobs 2 {mf:.2f} s ({n / mf:.1f} tex/s), "
          f"maketx x2 {mm:.2f} s ({n / mm:.1f} tex/s); ratio fourtex/maketx = {mf / mm:.2f} (target <= {target}); "
          f"CPU {cf:.2f} s vs {cm:.2f} s ({cf / cm:.2f})")
    bundles, txs = tree_bytes(work / "out"), tree_bytes(work / "tx")
    print(f"{label}: bytes: bundles {bundles / 1e6:.1f} MB, maketx .tx {txs / 1e6:.1f} MB: {bundles / txs:.2f}x "
          f"(target <= 2x for 8-bit sources, default storage)")
    return mf


def photo_sizes(photos: list[Path], work: Path) -> None:
    """Per photograph: the bundle's bytes under each storage against its .tx."""
    tx = work / "tx"
    time_maketx(photos, tx)
    for storage in ("auto", "half", "float"):
        out = work / f"photos_{storage}"
        time_fourtex(photos, out, "--storage", storage)
        per = [tree_bytes(out / f"{p.stem}.ftex") / (tx / f"{p.stem}.tx").stat().st_size for p in photos]
        total = tree_bytes(out) / tree_bytes(tx)
        print(f"photographs, --storage {storage}: bundles/.tx {total:.2f}x in all; per photograph "
              + ", ".join(f"{p.stem} {r:.2f}x" for p, r in zip(photos, per, strict=True)))


def storage_bound(photos: list[Path]) -> None:
    """Per photograph and storage: the largest code error of a reconstruction with every frequency, at any level.

    Computed from the error fields (the stored minus the exact values, band-limited to the
    level's grid, plus the out-of-band coefficients' rounding), one FFT a level: the
    same sums ``fourtex reconstruct`` of a bundle of ``--frequencies all`` makes, for
    photographs whose every-frequency bundle would not fit in memory.
    """
    from fourtex.core.levels import level_sizes
    from fourtex.formats.storage import choose_storage, stored
    from fourtex.io.colour import linear_to_srgb
    from fourtex.io.images import read_image
    from fourtex.preprocess.pyramid import band_limit, harsh_pyramid, level_spectrum_to_level0
    from fourtex.preprocess.spectrum import dft2

    for space in ("srgb", "linear"):
        for p in photos:
            image = read_image(p, colorspace=space)
            codes = np.rint((linear_to_srgb(image.pixels) if space == "srgb" else image.pixels) * 255)
            t = image.pixels
            h, w, _ = t.shape
            full = np.fft.fft2(t, axes=(0, 1))
            ky = np.fft.fftfreq(h, 1 / h).round().astype(int)
            kx = np.fft.fftfreq(w, 1 / w).round().astype(int)
            selfc = ((2 * ky[:, None]) % h == 0) & ((2 * kx[None, :]) % w == 0)
            factor = np.where(selfc, 1.0, 2.0)[:, :, None] / (w * h)
            coef = full * factor
            levels = harsh_pyramid(t, dft2(t))
            encode = linear_to_srgb if space == "srgb" else (lambda x: x)
            row = []
            for option in ("auto", "half", "float"):
                s = choose_storage(option, source_format=image.source_format, colorspace=image.colorspace,
                                   width=w, height=h, level0_is_source=True)
                dc = (stored(coef.real, s.freqsets, p).astype(np.float64) - coef.real
                      + 1j * (stored(coef.imag, s.freqsets, p).astype(np.float64) - coef.imag)) / factor
                worst = float(np.max(np.abs(encode(stored(t, s.mip, p, level0=True).astype(np.float64)) * 255
                                            - codes)))
                for L in range(1, len(levels)):
                    wl, hl = level_sizes(w, h)[L]
                    out = ~((np.abs(kx)[None, :] <= band_limit(wl, 0.8)) & (np.abs(ky)[:, None] <= band_limit(hl, 0.8)))
                    err = (level_spectrum_to_level0(stored(levels[L], s.mip, p).astype(np.float64) - levels[L], (h, w))
                           + np.fft.ifft2(dc * out[:, :, None], axes=(0, 1)).real)
                    worst = max(worst, float(np.max(np.abs(encode(t + err) * 255 - codes))))
                row.append(f"{option} {worst:.3f}")
            print(f"bound ({space}, {p.stem} {w}x{h}): largest code error at any level, every frequency: "
                  + ", ".join(row) + " (auto: < 0.5)")


def executor_overhead(src: Path, count: int, work: Path, runs: int) -> None:
    """--executor dask (LocalCluster) and processes against the local executor, alternating on one batch."""
    local, procs = [], []
    for _ in range(runs):
        local.append(time_fourtex(src, work / "local")[0])
        procs.append(time_fourtex(src, work / "procs", "--executor", "processes")[0])
    ml = statistics.median(local)
    mp = statistics.median(procs)
    print(f"--executor processes: {mp:.2f} s against local {ml:.2f} s: {(mp - ml) / count * 1000:+.0f} ms per texture "
          f"({100 * (mp / ml - 1):+.1f}%)")
    try:
        from distributed import LocalCluster  # deferred: dask is an optional extra
    except ImportError:
        print("dask: not installed (pip install 'fourtex[dask]'); skipped")
        return
    import logging

    for name in ("distributed", "distributed.nanny", "distributed.worker", "distributed.scheduler"):
        logging.getLogger(name).setLevel(logging.ERROR)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        addr = cluster.scheduler_address
        cold = time_fourtex(src, work / "dask", "--executor", "dask", "--scheduler", addr)[0]
        warm, local = [], []
        for _ in range(runs):
            warm.append(time_fourtex(src, work / "dask", "--executor", "dask", "--scheduler", addr)[0])
            local.append(time_fourtex(src, work / "local")[0])
    mw, ml = statistics.median(warm), statistics.median(local)
    for label, t in (("first run (workers import fourtex)", cold), ("warm workers, median", mw)):
        print(f"dask LocalCluster {label}: {t:.2f} s against local {ml:.2f} s (alternating): "
              f"{(t - ml) / count * 1000:+.0f} ms per texture ({100 * (t / ml - 1):+.1f}%, target <= +10%)")


def single_texture(one: Path, work: Path, runs: int = 3) -> None:
    """One texture's stages, ``--jobs 1``: medians of ``runs`` runs (one run's stages vary by 20-50% on a shared
    host)."""
    rep = work / "one.json"
    walls, rows, startups = [], [], []
    imports = "import fourtex.cli.main, fourtex.cli.preprocess, fourtex.batch.preprocess_job"
    mk = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run([tool("fourtex"), "preprocess", str(one), "-o", str(work / "one"), "--jobs", "1", "-q",
                        "--force", "--report", str(rep)], check=True)
        walls.append(time.perf_counter() - t0)
        mk.append(time_maketx([one], work / "one_tx")[0])  # the host's speed, at the same moment
        rows.append(json.loads(rep.read_text())["textures"][0]["timings"])
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", imports], check=True)
        startups.append(time.perf_counter() - t0)
    wall, startup = statistics.median(walls), statistics.median(startups)
    tm = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
    print(f"single texture {one.name}, medians of {runs} runs, wall {wall:.3f} s: start-up (imports) {startup:.3f} s, "
          + ", ".join(f"{k} {v:.3f} s" for k, v in tm.items())
          + f", other {wall - startup - sum(tm.values()):.3f} s (targets: sets <= 0.05 s, write <= 0.08 s); "
          + "sets " + "/".join(f"{r['sets']:.3f}" for r in rows)
          + ", write " + "/".join(f"{r['write']:.3f}" for r in rows))
    # The targets are seconds on the issue's machine; this host's speed moves by 2x within an hour, so
    # maketx on the same texture, between fourtex's runs, says how fast the host was meanwhile.
    mone = statistics.median(mk)
    scale = ISSUE_MAKETX_ONE / mone
    print(f"host speed: maketx on {one.name} took {mone:.3f} s (median of {runs}, between those runs) against about "
          f"{ISSUE_MAKETX_ONE:.3f} s on the issue's quiet machine ({ISSUE_MAKETX_32} s for 32 textures two at a time): "
          f"{1 / scale:.2f}x slower; at that speed the stages would be sets {tm['sets'] * scale:.3f} s, write "
          f"{tm['write'] * scale:.3f} s (an estimate, not the target's figure)")


def ensure_bytecode() -> str:
    """Compile fourtex's modules as ``pip install`` does, and say so.

    An installed fourtex has its bytecode (pip compiles it), and an editable one writes it
    on the first run -- unless ``PYTHONDONTWRITEBYTECODE`` is set, as on the machine these
    figures come from: every run then compiles some 40 modules from source, 0.2-0.3 s of
    start-up that no user pays (and that maketx, a binary, never does).
    """
    import compileall
    import importlib.util

    dirs = [Path(importlib.util.find_spec(name).origin).parent for name in ("fourtex", "fourtex.cli")]
    ok = all(compileall.compile_dir(str(d), quiet=1) for d in dict.fromkeys(dirs))
    env = " (PYTHONDONTWRITEBYTECODE is set here)" if os.environ.get("PYTHONDONTWRITEBYTECODE") else ""
    return f"bytecode of {', '.join(map(str, dict.fromkeys(dirs)))} compiled{env}" if ok else "bytecode: compile failed"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--count", type=int, default=32)
    ap.add_argument("--small", type=int, default=8, help="size of the small batch (0: skip)")
    ap.add_argument("--no-dask", action="store_true", help="skip the executor comparisons")
    ap.add_argument("--no-photos", action="store_true", help="skip the photographs (sizes and bound)")
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--big", type=int, default=4096, help="size of the peak-memory texture (0: skip)")
    ap.add_argument("--skip-direct", action="store_true")
    ap.add_argument("--preprocess-args", default="",
                    help="more fourtex preprocess arguments for the batch comparisons (e.g. '--scheme thesis')")
    args = ap.parse_args(argv)
    extra = shlex.split(args.preprocess_args)
    print(f"# {load()} (start)")
    ticks = cpu_ticks()
    print(f"# {ensure_bytecode()}, as pip install leaves an installed fourtex")
    work = Path(tempfile.mkdtemp(prefix="fourtex-bench-"))
    try:
        src = work / "textures"
        src.mkdir()
        paths = make_textures(src, args.count, args.size)
        print(f"# batch: {args.count} RGB {args.size}x{args.size} PNG textures, {os.cpu_count()} cores")
        time_fourtex(src, work / "warm")  # warm-up: page cache
        time_maketx(paths[:2], work / "warm_tx")
        compare_batch(f"{args.count} textures", src, paths, work, args.runs, 1.25, extra)
        if args.small and args.small < args.count:
            compare_batch(f"{args.small} textures", paths[:args.small], paths[:args.small], work, args.runs, 1.5,
                          extra)
        photos = [] if args.no_photos else copy_photos(work / "photos")
        if photos:
            compare_batch(f"{len(photos)} photographs", photos, photos, work, args.runs, 1.5, extra)
            photo_sizes(photos, work)
            storage_bound(photos)
        elif not args.no_photos:
            print("photographs: scikit-image not installed (pip install scikit-image); skipped")
        if not args.no_dask:
            executor_overhead(src, args.count, work, args.runs)
        single_texture(paths[0], work)
        if not args.skip_direct:
            from fourtex.io.images import read_image
            from fourtex.preprocess.spectrum import dft2

            img = read_image(paths[0]).pixels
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
    print(f"# {load()} (end); {steal_since(ticks)} during the run")
    return 0


if __name__ == "__main__":
    sys.exit(main())
