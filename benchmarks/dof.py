"""Benchmark: what see-through depth of field costs -- gather, layered 1/2/4/8 and the thin-lens reference.

On ``samples/scenes/dof_fence.toml`` at 512 x 512 (default) every method renders the
whole frame (geometry, texture filtering, shading and depth of field: the time a user
waits for a frame); the reference renders once with the scene's ``dof_samples``. The
RMSE of each row is against the reference over the frame and over the see-through
mask (:func:`fourtex.preview.dof.layers.see_through_mask`). Times are the median over
``--repeat`` renders after a warm-up (numba compilation, in-memory pre-processing), as
wall seconds and as CPU seconds of the process (all threads), the latter a figure a
shared machine distorts less.

Targets (issue 10, 2 cores): layered with 4 layers at most 2 s per 512^2 frame, a
see-through RMSE at least 2x lower than gather, and at least 50x faster than the
converged reference. The script prints each as a ratio and says whether it is met.

    python benchmarks/dof.py [SCENE] [--size 512] [--repeat 3] [--samples N] [--json out.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", nargs="?", type=Path, default=ROOT / "samples/scenes/dof_fence.toml")
    ap.add_argument("--size", type=int, default=512, help="square image size")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--samples", type=int, default=None, help="reference lens samples (default: the scene's)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)

    import numpy as np

    from fourtex.analysis.metrics import rmse
    from fourtex.preview.dof.layers import see_through_mask
    from fourtex.preview.pipeline import render
    from fourtex.preview.scene import load_scene

    def with_cam(sc, **keys):
        return dataclasses.replace(sc, camera=dataclasses.replace(sc.camera, extra={**sc.camera.extra, **keys}))

    sc = load_scene(args.scene, size=(args.size, args.size))
    if args.samples:
        sc = with_cam(sc, dof_samples=args.samples)
    rows = [("pinhole", {"aperture": 0.0}), ("gather", {"dof": "gather"})]
    rows += [(f"layered {k}", {"dof": "layered", "dof_layers": k}) for k in (1, 2, 4, 8)]
    rows.append(("layered 4 thesis", {"dof": "layered", "dof_layers": 4, "dof_order": "thesis"}))

    def timed(scene):
        c0, w0 = time.process_time(), time.perf_counter()
        r = render(scene, progress=False)
        return r, time.perf_counter() - w0, time.process_time() - c0

    print(f"{args.scene.name} {args.size}x{args.size}, {os.cpu_count()} cpus, median of {args.repeat}; "
          "machine load: " + " ".join(f"{x:.1f}" for x in os.getloadavg()))
    ref, ref_wall, ref_cpu = timed(with_cam(sc, dof="reference"))
    conv = ref.data["dof"]["convergence"]
    mask_r = render(with_cam(sc, dof="layered", dof_layers=8), progress=False)
    mask = see_through_mask(mask_r.data["dof"]["abuffer"])
    print(f"reference: {conv.samples} lens rays/pixel, {ref_wall:.1f} s wall, {ref_cpu:.1f} s cpu, "
          f"estimated RMS error {conv.rms_error:.5f}; see-through mask {int(mask.sum())} pixels")
    out = {"scene": args.scene.name, "size": args.size, "machine": {"cpus": os.cpu_count(),
           "python": platform.python_version(), "load": list(os.getloadavg())},
           "reference": {"seconds": ref_wall, "cpu_seconds": ref_cpu, **conv.to_json()}, "rows": []}
    print(f"{'row':<18s} {'seconds':>8s} {'cpu s':>7s} {'dof s':>7s} {'RMSE':>9s} {'RMSE mask':>10s} {'x faster':>9s}")
    for label, keys in rows:
        s2 = with_cam(sc, **keys)
        render(s2.with_size((16, 16)), progress=False)  # warm-up: numba, pre-processing
        runs = [timed(s2) for _ in range(args.repeat)]
        r = runs[-1][0]
        wall = float(np.median([w for _, w, _ in runs]))
        cpu = float(np.median([c for _, _, c in runs]))
        dof = float(np.median([sum(s for n, s in x.stats.stages if n == "dof") for x, _, _ in runs]))
        e, em = rmse(r.image, ref.image), rmse(r.image, ref.image, mask=mask) if mask.any() else float("nan")
        print(f"{label:<18s} {wall:8.3f} {cpu:7.3f} {dof:7.3f} {e:9.5f} {em:10.5f} {ref_wall / wall:9.1f}")
        out["rows"].append({"label": label, "seconds": wall, "cpu_seconds": cpu, "dof_seconds": dof, "rmse": e,
                            "rmse_mask": em, "speedup_vs_reference": ref_wall / wall})
    by = {d["label"]: d for d in out["rows"]}
    l4, g = by["layered 4"], by["gather"]
    checks = [
        ("layered 4 seconds per frame <= 2 (wall)", l4["seconds"], l4["seconds"] <= 2.0),
        ("layered 4 cpu seconds / 2 cores <= 2", l4["cpu_seconds"] / 2, l4["cpu_seconds"] / 2 <= 2.0),
        ("see-through RMSE gather / layered 4 >= 2", g["rmse_mask"] / l4["rmse_mask"],
         g["rmse_mask"] / l4["rmse_mask"] >= 2.0),
        ("reference seconds / layered 4 seconds >= 50", ref_wall / l4["seconds"], ref_wall / l4["seconds"] >= 50),
    ]
    print("\ntargets:")
    for name, value, ok in checks:
        print(f"  {name:<46s} {value:9.3f}  {'met' if ok else 'MISSED'}")
    out["targets"] = [{"target": n, "value": v, "met": bool(ok)} for n, v, ok in checks]
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
