"""fourtex samplers versus OpenImageIO's TextureSystem on the sample slope scene.

Usage: python benchmarks/sampler_vs_oiio.py [--size 512x512] [--runs 3] [--scene PATH]

Same scene, same pixels (the scene's texture lookups), same run: median seconds of
``runs`` timed runs of only the filter calls (numba compiled, pre-processing and
``maketx`` done beforehand in an untimed warm-up; see :func:`fourtex.analysis.compare.compare_scene`).
Prints seconds, the ratio to the OpenImageIO peer, the target, and each row's RMSE
against the ``reference`` (linear light, textured pixels), plus the RMSE between fourtex
trilinear and OIIO trilinear (their level-choice rules differ; reported, not asserted).

Targets (2-core machine): trilinear <= 0.5x OIIO trilinear; EWA <= 1.0x OIIO aniso
with lower RMSE; fourier n = 64 <= 3 s. OIIO's times include one Python call per
pixel (its Python binding has no batched lookup).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from fourtex.analysis.compare import REFERENCE_ROW, RowSpec, compare_scene, rmse
from fourtex.preview.scene import load_scene

HERE = Path(__file__).resolve().parent
SLOPE = HERE.parent / "samples" / "scenes" / "slope.toml"

ROWS = [
    RowSpec("trilinear", "trilinear"),
    RowSpec("ewa", "ewa"),
    RowSpec("fourier n=64", "fourier", {"frequencies": 64}),
    RowSpec("oiio-trilinear", "oiio-trilinear", precision="float32"),
    RowSpec("oiio-aniso", "oiio-aniso", precision="float32"),
]
#: row -> (peer it is measured against, target time ratio) or (None, target seconds).
TARGETS = {"trilinear": ("oiio-trilinear", 0.5), "ewa": ("oiio-aniso", 1.0), "fourier n=64": (None, 3.0)}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", type=Path, default=SLOPE)
    ap.add_argument("--size", default="512x512", help="WxH")
    ap.add_argument("--runs", type=int, default=3)
    a = ap.parse_args(argv)
    w, h = (int(x) for x in a.size.lower().split("x"))
    scene = load_scene(a.scene, size=(w, h))
    t0 = time.perf_counter()
    rows = compare_scene(scene, rows=ROWS, runs=a.runs, frames=1, progress=None)
    wall = time.perf_counter() - t0
    by = {r.label: r for r in rows}
    print(f"scene {a.scene.name} at {w}x{h}: {rows[0].pixels} lookups, {a.runs} runs (reference 1), "
          f"{os.cpu_count()} cpus, total wall {wall:.1f} s")
    print()
    print("| row | seconds | ratio to peer | target | RMSE vs reference |")
    print("|---|---:|---:|---|---:|")
    for r in rows:
        peer, target = TARGETS.get(r.label, (None, None))
        if peer is not None:
            ratio = r.seconds / by[peer].seconds
            ok = "met" if ratio <= target else "missed"
            extra = ""
            if r.label == "ewa":
                extra = f", RMSE {'lower' if r.rmse < by[peer].rmse else 'NOT lower'}"
            tgt = f"<= {target}x {peer} ({ok}{extra})"
            rat = f"{ratio:.3f}x {peer}"
        elif target is not None:
            rat, tgt = "—", f"<= {target} s ({'met' if r.seconds <= target else 'missed'})"
        else:
            rat, tgt = "—", ""
        print(f"| {r.label} | {r.seconds:.4f} | {rat} | {tgt} | {r.rmse:.5f} |")
    tri, otri = by["trilinear"], by["oiio-trilinear"]
    print()
    print(f"RMSE fourtex trilinear vs OIIO trilinear: {rmse(tri.image, otri.image, mask=tri.mask):.5f} "
          "(level-choice rules differ)")
    print("OIIO times include one Python call per pixel.")
    ref = by[REFERENCE_ROW.label]
    if ref.extra.get("reference_samples"):
        st = ref.extra["reference_samples"]
        print(f"reference: {st.get('samples', 0)} bilinear samples, {st.get('capped', 0)} pixels at the "
              f"sample cap")


if __name__ == "__main__":
    main()
