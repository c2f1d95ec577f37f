"""fourtex samplers versus OpenImageIO's TextureSystem, per core, on the sample slope scene.

Usage: python benchmarks/sampler_vs_oiio.py [--size 512x512] [--runs 5] [--scene PATH]
       [--threads N] [--no-native] [--no-python-peer] [--rows-dir DIR]

Same scene, same lookups (the scene's textured pixels, their (s, t, J)), same run.
Three kinds of row:

* **fourtex** filters (trilinear, EWA, Fourier n = 64; float64 and float32), timed
  on one thread and on ``--threads`` (default all cores; ``numba.set_num_threads``
  limits both the row-block threads and the ``parallel=True`` kernels);
* **python peer**: ``fourtex.sampling.oiio_peer.sample_oiio``, OpenImageIO through its
  Python binding, one ``texture()`` call per pixel (one thread);
* **native peer**: the C++ harness ``benchmarks/oiio_native/oiio_bench.cpp`` (built
  here when ``g++`` and ``libopenimageio-dev`` are installed; otherwise skipped with
  the install command), the same float32 arguments the Python peer passes, the same
  ``.tx`` (``build_tx``'s maketx output), one TextureSystem per thread, texture handle
  and per-thread info, tile cache warmed by an untimed pass.

Every timed figure is the median of ``--runs`` runs; numba compilation, pre-processing
and ``maketx`` happen beforehand. ``ns/lookup/core`` is wall time x threads / lookups
(what one core spends per lookup; on a loaded machine it over-states), ``cpu ns`` the
process (or, native, the threads') CPU time per lookup, which contention disturbs
less. The targets (issue 12) compare single-thread figures: trilinear <= 1.0x native
trilinear, EWA <= 2.0x native aniso (stretch 1.0x) with lower error, Fourier n = 64
<= EWA. RMSE is in linear light over the textured pixels against the ``reference``
(bilinear reconstruction) and, when the reference offers
``reconstruction="bandlimited"``, against the band-limited truth as well.
"""

from __future__ import annotations

import argparse
import inspect
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numba
import numpy as np

from fourtex.analysis.metrics import rmse
from fourtex.preview.pipeline import trace_scene
from fourtex.preview.scene import load_scene
from fourtex.sampling.filters import SampleCapWarning, get_filter
from fourtex.sampling.oiio_peer import build_tx, oiio_arguments, sample_oiio

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "oiio_native"))
import native  # noqa: E402  (benchmarks/oiio_native/native.py)

SLOPE = HERE.parent / "samples" / "scenes" / "slope.toml"

#: (label, filter, options, precision)
FOURTEX_ROWS = [
    ("trilinear", "trilinear", {}, "float64"),
    ("trilinear f32", "trilinear", {}, "float32"),
    ("ewa", "ewa", {}, "float64"),
    ("ewa f32", "ewa", {}, "float32"),
    ("fourier n=64", "fourier", {"frequencies": 64}, "float64"),
    ("fourier n=64 f32", "fourier", {"frequencies": 64}, "float32"),
]
PEER_MODES = {"trilinear": "trilinear", "aniso": "aniso"}
#: fourtex row -> (peer row, target ratio, stretch ratio or None), single-thread figures.
TARGETS = {
    "trilinear": ("native trilinear", 1.0, None),
    "ewa": ("native aniso", 2.0, 1.0),
    "fourier n=64": ("ewa", 1.0, None),
}
#: Rows whose target also asks for a lower error than the peer's.
KEEP_ERROR = {"ewa"}


class Lookups:
    """The scene's lookups per textured object, and how to compose and measure images."""

    def __init__(self, scene):
        self.trace = trace_scene(scene)
        self.objects = [lk for lk in self.trace.lookups if len(lk)]
        H, W = self.trace.camera.height, self.trace.camera.width
        m = np.zeros(H * W, dtype=bool)
        for lk in self.objects:
            m[lk.index] = True
        self.mask = m.reshape(H, W)
        self.n = sum(len(lk) for lk in self.objects)
        self.sigma = float(scene.sigma)

    def image(self, outs: dict) -> np.ndarray:
        return self.trace.compose(outs)


def _time_objects(lk: Lookups, call, runs: int):
    """Median wall and CPU seconds over ``runs`` passes of ``call(o)`` over every object (only the calls
    timed); and the last pass's outputs, ``{object: call(o)}``."""
    walls, cpus, outs = [], [], None
    for _ in range(runs):
        w = c = 0.0
        res = {}
        for o in lk.objects:
            t0, c0 = time.perf_counter(), time.process_time()
            res[o.object] = call(o)
            w += time.perf_counter() - t0
            c += time.process_time() - c0
        walls.append(w)
        cpus.append(c)
        outs = res
    return float(np.median(walls)), float(np.median(cpus)), outs


def time_fourtex(lk: Lookups, name, options, precision, threads: int, runs: int):
    """Median wall and CPU seconds over ``runs`` filterings of every lookup; and the outputs."""
    fn = get_filter(name)
    numba.set_num_threads(threads)
    for o in lk.objects:  # compile and pre-process, untimed
        fn(o.texture, o.s[:16], o.t[:16], o.J[:16], sigma=lk.sigma, precision=precision, **options)
    timed = _time_objects(
        lk, lambda o: fn(o.texture, o.s, o.t, o.J, sigma=lk.sigma, precision=precision, **options), runs)
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    return timed


def time_python_peer(lk: Lookups, mode: str, runs: int):
    txs = {o.object: build_tx(o.texture) for o in lk.objects}
    for o in lk.objects:  # warm the binding's tile cache with one full pass
        sample_oiio(txs[o.object], o.s, o.t, o.J, mode=mode, sigma=lk.sigma)
    return _time_objects(lk, lambda o: sample_oiio(txs[o.object], o.s, o.t, o.J, mode=mode, sigma=lk.sigma), runs)


def write_native_rows(lk: Lookups, rows_dir: Path) -> dict:
    """One FTXROWS1 file per object; returns {object: (rows path, tx path, channels)}."""
    files = {}
    for o in lk.objects:
        tx = build_tx(o.texture)
        H, W, C = o.texture.pixels.shape
        ok, args = oiio_arguments(o.s, o.t, o.J, W, H, sigma=lk.sigma)
        path = rows_dir / f"rows_{o.object}.bin"
        native.write_rows(path, ok, args, C)
        files[o.object] = (path, tx, C)
    return files


def time_native(files: dict, mode: str, threads: int, runs: int, rows_dir: Path):
    w = c = 0.0
    outs, version = {}, ""
    for obj, (path, tx, C) in files.items():
        res, vals = native.run(path, tx, mode, threads=threads, repeats=runs, channels=C,
                               out_path=rows_dir / f"out_{obj}_{mode}_{threads}.f32")
        w += res["wall_seconds"]
        c += res["cpu_seconds"]
        outs[obj] = vals.astype(np.float64)
        version = res["oiio_version"]
    return w, c, outs, version


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", type=Path, default=SLOPE)
    ap.add_argument("--size", default="512x512", help="WxH")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--threads", type=int, default=numba.config.NUMBA_NUM_THREADS,
                    help="threads of the all-core rows (default: all cores)")
    ap.add_argument("--no-native", action="store_true", help="skip the C++ harness")
    ap.add_argument("--no-python-peer", action="store_true", help="skip OIIO through Python")
    ap.add_argument("--rows-dir", type=Path, default=None,
                    help="keep the harness's row and output files here (default: a temporary folder)")
    a = ap.parse_args(argv)
    w, h = (int(x) for x in a.size.lower().split("x"))
    scene = load_scene(a.scene, size=(w, h))
    t_start = time.perf_counter()
    lk = Lookups(scene)
    thread_counts = sorted({1, max(1, a.threads)})
    print(f"scene {a.scene.name} at {w}x{h}: {lk.n} lookups, {a.runs} runs per row (median), "
          f"{os.cpu_count()} cpus, threads {thread_counts}, load average "
          f"{' '.join(f'{x:.1f}' for x in os.getloadavg())}")

    # Ground truths.
    ref_fn = get_filter("reference")
    truths = {"reference": {}}
    # A filter record lists its options; an older tree's reference was a plain function.
    names = ref_fn.option_names() if hasattr(ref_fn, "option_names") else inspect.signature(ref_fn).parameters
    if "reconstruction" in names:
        truths["band-limited"] = {"reconstruction": "bandlimited"}
    truth_images = {}
    for label, opts in truths.items():
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SampleCapWarning)
            outs = {o.object: ref_fn(o.texture, o.s, o.t, o.J, sigma=lk.sigma, **opts) for o in lk.objects}
        truth_images[label] = lk.image(outs)
        print(f"{label}: {time.perf_counter() - t0:.1f} s")
    if "band-limited" not in truths:
        print("band-limited truth: not available (the reference has no reconstruction option yet)")

    results = []  # (label, kind, threads, wall, cpu, image)
    for label, name, opts, precision in FOURTEX_ROWS:
        for nt in thread_counts:
            wall, cpu, outs = time_fourtex(lk, name, opts, precision, nt, a.runs)
            results.append((label, "fourtex", nt, wall, cpu, lk.image(outs)))
    peer_images = {}
    if not a.no_python_peer:
        for mode in PEER_MODES:
            wall, cpu, outs = time_python_peer(lk, mode, a.runs)
            peer_images[mode] = (outs, lk.image(outs))
            results.append((f"python {mode}", "python peer", 1, wall, cpu, peer_images[mode][1]))
    native_images, version = {}, None
    why = None if not a.no_native else "--no-native"
    if why is None:
        why = native.missing()
    if why is None:
        with tempfile.TemporaryDirectory() as tmp:
            rows_dir = a.rows_dir or Path(tmp)
            rows_dir.mkdir(parents=True, exist_ok=True)
            files = write_native_rows(lk, rows_dir)
            for mode in PEER_MODES:
                for nt in thread_counts:
                    wall, cpu, outs, version = time_native(files, mode, nt, a.runs, rows_dir)
                    native_images.setdefault(mode, (outs, lk.image(outs)))
                    results.append((f"native {mode}", "native peer", nt, wall, cpu, lk.image(outs)))

    print()
    cols = list(truth_images)
    print("| row | kind | threads | wall s | ns/lookup/core | cpu ns/lookup | "
          + " | ".join(f"RMSE vs {c}" for c in cols) + " |")
    print("|---|---|---:|---:|---:|---:|" + "---:|" * len(cols))
    for label, kind, nt, wall, cpu, img in results:
        errs = " | ".join(f"{rmse(img, truth_images[c], mask=lk.mask):.5f}" for c in cols)
        print(f"| {label} | {kind} | {nt} | {wall:.4f} | {wall * nt * 1e9 / lk.n:.0f} | "
              f"{cpu * 1e9 / lk.n:.0f} | {errs} |")

    single = {r[0]: r for r in results if r[2] == 1}
    print()
    print("Per-core ratios (single-thread figures of this run):")
    print()
    print("| row | against | ratio (wall) | ratio (cpu) | target | met (cpu) | error |")
    print("|---|---|---:|---:|---|---|---|")
    for row, (peer, target, stretch) in TARGETS.items():
        if row not in single or peer not in single:
            print(f"| {row} | {peer} | — | — | <= {target}x | not measured | |")
            continue
        r, p = single[row], single[peer]
        rw, rc = r[3] / p[3], r[4] / p[4]
        met = "met" if rc <= target else "missed"
        if stretch is not None:
            met += f"; stretch <= {stretch}x {'met' if rc <= stretch else 'missed'}"
        e_r = rmse(r[5], truth_images["reference"], mask=lk.mask)
        e_p = rmse(p[5], truth_images["reference"], mask=lk.mask)
        err = f"RMSE {e_r:.5f} vs {e_p:.5f}"
        if row in KEEP_ERROR:
            err += f" ({'lower' if e_r < e_p else 'NOT lower'})"
        print(f"| {row} | {peer} | {rw:.3f}x | {rc:.3f}x | <= {target}x | {met} | {err} |")

    print()
    if why is not None:
        print(f"native peer: skipped ({why})")
    else:
        print(f"native peer: OpenImageIO {version} (C++); python peer: OpenImageIO "
              f"{__import__('OpenImageIO').__version__}")
        for mode in PEER_MODES:
            if mode not in peer_images:
                continue
            a_out, a_img = native_images[mode]
            b_out, b_img = peer_images[mode]
            diff = max(float(np.abs(a_out[k] - b_out[k]).max()) for k in a_out)
            same = sum(int(np.all(a_out[k] == b_out[k], axis=1).sum()) for k in a_out)
            print(f"native vs python {mode}: max |diff| {diff:.3g}, identical rows {same}/{lk.n}, "
                  f"image RMSE between them {rmse(a_img, b_img, mask=lk.mask):.3g}")
    print(f"total wall {time.perf_counter() - t_start:.1f} s")


if __name__ == "__main__":
    main()
