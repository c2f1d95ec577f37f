"""The spline scheme against EWA and the thesis scheme on one scene: issue 20's table, both truths.

Usage: python benchmarks/spline_table.py [SCENE] [--size 512x512] [--runs 3] [--truths bilinear,bandlimited]
       [--rows default|all] [--frames 0] [--texture FILE]

For the scene's textured lookups (every object), prints one row per variant: RMSE against
the band-limited truth and against the bilinear truth (docs/ground-truths.md), CPU time
per lookup on one thread, that time over EWA's, texture memory (base plus sets over the
float32 texture; EWA reads the 1.33x box pyramid) and, with ``--frames F``, flicker over an
F-frame sub-pixel pan (compare's, docs/design.md §9) against the band-limited truth.
``--texture`` puts another image (a path, or a name in ``samples/textures``) on the scene's
first textured object: a texture the scheme was not tuned on, in a tuned view.

Timing: one thread (``numba.set_num_threads(1)``), CPU time (``time.process_time``), every
variant's runs alternating with EWA's in the same process, the median of ``--runs``; x EWA
is the median of the per-run ratios, which a shared machine disturbs least. Compilation and
pre-processing are not timed. The truths' noise floors (RMS of their per-pixel error
estimates) are printed: RMSE differences below twice a floor are ties.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import time
import warnings
from pathlib import Path

import numba
import numpy as np

from fourtex.analysis.metrics import flicker
from fourtex.core.levels import level_sizes
from fourtex.preview.pipeline import pan_shift, trace_scene
from fourtex.preview.scene import load_scene, loads_scene
from fourtex.sampling.filters import SampleCapWarning, get_filter

HERE = Path(__file__).resolve().parent
SLOPE = HERE.parent / "samples" / "scenes" / "slope.toml"

#: (label, filter, options, precision): the issue's rows, then the spline scheme's variants.
DEFAULT_ROWS = [
    ("EWA", "ewa", {}, "float64"),
    ("thesis fourier n=64", "fourier", {"scheme": "thesis", "frequencies": 64}, "float64"),
    ("spline base only (no terms)", "fourier", {"scheme": "spline", "frequencies": 0}, "float64"),
    ("spline, isotropic base (probes=1)", "fourier", {"scheme": "spline", "probes": 1}, "float64"),
    ("spline (defaults)", "fourier", {"scheme": "spline"}, "float64"),
    ("spline f32", "fourier", {"scheme": "spline"}, "float32"),
]
MORE_ROWS = [
    ("spline budget=1.5", "fourier", {"scheme": "spline", "budget": 1.5}, "float64"),
    ("spline budget=2", "fourier", {"scheme": "spline", "budget": 2.0}, "float64"),
    ("spline budget=3", "fourier", {"scheme": "spline", "budget": 3.0}, "float64"),
    ("spline auto", "fourier", {"scheme": "spline", "gamma0": "auto", "gamma": "auto", "lod_shift": "auto"},
     "float64"),
    ("spline gamma0=0.6", "fourier", {"scheme": "spline", "gamma0": 0.6}, "float64"),
    ("spline gamma0=1.3", "fourier", {"scheme": "spline", "gamma0": 1.3}, "float64"),
]


def with_texture(scene_path: Path, texture: str):
    """The scene with ``texture`` (a path, or a file name or stem in samples/textures) on its first textured object."""
    lib = HERE.parent / "samples" / "textures"
    path = Path(texture)
    if not path.exists():
        path = next((p for p in lib.iterdir() if texture in (p.name, p.stem)), path)
    text = re.sub(r'texture\s*=\s*"[^"]*"', f'texture = "{path.resolve().as_posix()}"', scene_path.read_text(),
                  count=1)
    return loads_scene(text, base_dir=scene_path.parent)


def memory(texture, name, options) -> float:
    """Texture memory of a variant: base plus sets over the float32 texture (EWA: its box pyramid)."""
    h, w, c = texture.pixels.shape
    original = w * h * c * 4
    if name == "ewa":
        return sum(a * b for a, b in level_sizes(w, h)) * c * 4 / original
    pre = {k: v for k, v in options.items() if k not in ("frequencies",)}
    data = texture.fourier(**pre) if pre else texture.fourier(frequencies=256)
    levels = sum(lv.shape[0] * lv.shape[1] for lv in data.levels) * c * 4
    tpf = -(-(2 + 2 * c) // 4)
    if getattr(data, "spline", None) is not None:
        from fourtex.formats.spline_layout import row_layout
        per_row, rows = row_layout(data.sets.entries)
        sets = per_row * rows * tpf * 16
    else:
        n = options.get("frequencies") or data.sets.capacity
        sets = len(data.sets.bins) * min(n, data.sets.capacity) * tpf * 16
    return (levels + sets) / original


def run_rows(objs, sigma, spec, runs):
    """Outputs of every row, and per row the CPU seconds of each run alternated with EWA's."""
    ewa = get_filter("ewa")
    n = sum(len(o.s) for o in objs)
    outs, times = {}, {}
    for label, name, opts, prec in spec:
        fn = get_filter(name)
        for o in objs:  # compile and pre-process, untimed
            fn(o.texture, o.s[:8], o.t[:8], o.J[:8], sigma=sigma, precision=prec, **opts)
        own, ref = [], []
        for _ in range(runs):
            for f, o_, p_, acc in ((fn, opts, prec, own), (ewa, {}, "float64", ref)):
                c0 = time.process_time()
                res = [f(o.texture, o.s, o.t, o.J, sigma=sigma, precision=p_, **o_) for o in objs]
                acc.append(time.process_time() - c0)
                if f is fn:
                    outs[label] = res
        times[label] = (np.median(own) / n * 1e9, float(np.median(np.array(own) / np.array(ref))))
    return outs, times


def truths(objs, sigma, names):
    """Per truth: the outputs and the noise floor (RMS of the per-pixel error estimate)."""
    ref = get_filter("reference")
    out = {}
    for t in names:
        vals, errs = [], []
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SampleCapWarning)
            for o in objs:
                stats = {}
                vals.append(ref(o.texture, o.s, o.t, o.J, sigma=sigma, reconstruction=t, stats=stats))
                errs.append(np.asarray(stats["error"], float))
        e = np.concatenate(errs)
        out[t] = (vals, float(np.sqrt(np.mean(e[np.isfinite(e)] ** 2))))
    return out


def rmse(a, b) -> float:
    a, b = np.concatenate(a), np.concatenate(b)
    return float(np.sqrt(np.mean((a - b) ** 2)))


def flicker_of(scene, size, spec, frames, sigma):
    """Flicker against the band-limited truth over a sub-pixel pan, per row label (compare's metric).

    Per frame the lookups land in pixel images; the pixels textured in every frame count.
    """
    w, h = size
    per = {label: [] for label, *_ in spec}
    refs, masks = [], []

    def image(objs, outs):
        img = np.zeros((h * w, outs[0].shape[1]))
        for o, v in zip(objs, outs, strict=True):
            img[o.index] = v
        return img

    for f in range(frames):
        tr = trace_scene(scene, size=size, shift=pan_shift(f, frames))
        objs = [lk for lk in tr.lookups if len(lk)]
        m = np.zeros(h * w, bool)
        for o in objs:
            m[o.index] = True
        masks.append(m)
        refs.append(image(objs, [get_filter("reference")(o.texture, o.s, o.t, o.J, sigma=sigma,
                                                         reconstruction="bandlimited") for o in objs]))
        for label, name, opts, prec in spec:
            per[label].append(image(objs, [get_filter(name)(o.texture, o.s, o.t, o.J, sigma=sigma, precision=prec,
                                                            **opts) for o in objs]))
    mask = np.logical_and.reduce(masks)
    return {label: flicker(np.stack(imgs), np.stack(refs), mask=mask) for label, imgs in per.items()}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", nargs="?", type=Path, default=SLOPE)
    ap.add_argument("--size", default="512x512", help="WxH")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--truths", default="bandlimited,bilinear")
    ap.add_argument("--rows", choices=("default", "all"), default="default")
    ap.add_argument("--frames", type=int, default=0, help="flicker over this many frames of a pan (0: none)")
    ap.add_argument("--texture", default=None, help="another texture on the scene's first textured object")
    args = ap.parse_args(argv)
    size = tuple(int(x) for x in args.size.lower().split("x"))
    scene = with_texture(args.scene, args.texture) if args.texture else load_scene(args.scene)
    numba.set_num_threads(1)
    tr = trace_scene(scene, size=size)
    objs = [lk for lk in tr.lookups if len(lk)]
    n = sum(len(o.s) for o in objs)
    spec = DEFAULT_ROWS + (MORE_ROWS if args.rows == "all" else [])
    load = os.getloadavg()
    where = f"{args.scene.name}{' with ' + args.texture if args.texture else ''} at {size[0]}x{size[1]}"
    print(f"# {where}: {n:,} lookups on {len(objs)} object(s); "
          f"load average {load[0]:.1f} on {os.cpu_count()} cores")
    names = [t.strip() for t in args.truths.split(",") if t.strip()]
    c0 = time.perf_counter()
    tru = truths(objs, float(scene.sigma), names)
    print(f"# truths in {time.perf_counter() - c0:.0f} s; noise floors: "
          + ", ".join(f"{t} {tru[t][1]:.3g}" for t in names))
    outs, times = run_rows(objs, float(scene.sigma), spec, args.runs)
    fl = flicker_of(scene, size, spec, args.frames, float(scene.sigma)) if args.frames > 1 else {}
    heads = [t for t in names] + ["ns/lookup", "x EWA", "memory"] + (["flicker bl"] if fl else [])
    print("| variant | " + " | ".join(heads) + " |")
    print("|---|" + "---:|" * len(heads))
    tex = objs[0].texture
    for label, name, opts, _prec in spec:
        cells = [f"{rmse(outs[label], tru[t][0]):.5f}" for t in names]
        ns, ratio = times[label]
        cells += [f"{ns:.0f}", f"{ratio:.2f}", f"{memory(tex, name, opts):.2f}"]
        if fl:
            cells.append(f"{fl[label]:.5f}")
        print(f"| {label} | " + " | ".join(cells) + " |")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
