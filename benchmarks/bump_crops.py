"""Benchmark: bump methods against the converged reference on the central crops of the bump scenes.

The crops keep the full frames' footprints (the scene's own resolution, a narrower field
of view), so they measure the full-frame errors at the pixels' scale for a fraction of
the converged reference's cost. Rows: the single half-texel lattice, average, Toksvig
and SBM k = 1, 2, 4, 8, 16 learnt from the continuous field and from texel centres
(``sbm_learn_from``); the reference's noise floor (its RMS per-pixel error estimate,
times the plate's colour) and unconverged pixels are printed with them.

    python benchmarks/bump_crops.py [--crop 32] [--save DIR] [SCENE ...]

``--crop`` at least the frame's size measures the full frame. ``--save DIR`` keeps every
row's image, the reference's per-pixel error estimate and the mask (``DIR/<scene>.npz``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
KS = (1, 2, 4, 8, 16)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="*", type=Path,
                    default=[ROOT / "samples/scenes/bump_reeded.toml", ROOT / "samples/scenes/bump_grid.toml"])
    ap.add_argument("--crop", type=int, default=32)
    ap.add_argument("--save", type=Path, default=None)
    args = ap.parse_args(argv)

    from fourtex.analysis.bump_compare import crop_scene, with_bump
    from fourtex.preview.pipeline import render
    from fourtex.preview.scene import load_scene

    def var(sc, **kw):
        return dataclasses.replace(sc, objects=tuple(dataclasses.replace(o, extra={**o.extra, **kw})
                                                     for o in sc.objects))

    warnings.simplefilter("ignore")
    for path in args.scenes:
        sc = crop_scene(load_scene(path), args.crop)
        t = time.perf_counter()
        cpu = time.process_time()
        r = render(with_bump(sc, "reference"), progress=False)
        secs = time.perf_counter() - t
        cpu = time.process_time() - cpu
        obj = next(iter(r.data["bump_reference"]))
        rep = r.data["bump_reference"][obj][1]
        tint = float(np.max(sc.objects[obj].color))
        m = (r.obj >= 0) & r.valid
        ref = r.image

        images = {"reference": ref}

        def err(img, name, images=images, ref=ref, m=m):
            images[name] = img
            return round(float(np.sqrt(np.mean((img - ref)[m] ** 2))), 4)

        res = {"reference_seconds": round(secs, 1), "reference_cpu_seconds": round(cpu, 1),
               "samples": int(rep.samples), "capped": int(rep.capped.sum()),
               "noise_floor": round(tint * float(np.sqrt(np.mean(rep.error ** 2))), 4),
               "unconverged": int(rep.unconverged.sum()), "pixels": int(m.sum()),
               "single 0.5 lattice": err(render(var(with_bump(sc, "reference"), bump_reference_converge=False),
                                                progress=False).image, "single")}
        for meth in ("average", "toksvig"):
            res[meth] = err(render(with_bump(sc, meth), progress=False).image, meth)
        for lf in ("continuous", "texels"):
            res[f"sbm {lf} k={'/'.join(map(str, KS))}"] = [
                err(render(var(with_bump(sc, "sbm", k), sbm_learn_from=lf), progress=False).image, f"sbm_{lf}_{k}")
                for k in KS]
        print(path.name, args.crop, json.dumps(res), flush=True)
        if args.save is not None:
            args.save.mkdir(parents=True, exist_ok=True)
            idx, _ = r.data["bump_reference"][obj]
            np.savez_compressed(args.save / f"{path.stem}.npz", mask=m, error=rep.error, error_rows=idx,
                                unconverged=rep.unconverged, **images)
    return 0


if __name__ == "__main__":
    sys.exit(main())
