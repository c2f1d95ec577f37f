"""Measurement behind the depth-of-field choices (docs/dof.md "Measurements", docs/choices.md).

For each scene (default: the three dof sample scenes at 96 x 96) renders the thin-lens
reference once (``--samples`` lens rays per pixel) and measures against it, over the
frame and over the see-through mask: gather; layered with 1, 2, 4 and 8 layers in both
accumulation orders; layered 4 without the thesis's culling; and layered 4 with the
Gaussian of the disk's own variance (``sigma = R / 2``) instead of ``DISK_SIGMA``.
Error figures are deterministic; no timing is printed.

    python benchmarks/dof_choices.py [SCENE ...] [--size 96] [--samples 256] [--json out.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENES = [ROOT / f"samples/scenes/{n}.toml" for n in ("dof_fence", "dof_spheres", "dof_far")]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="*", type=Path, default=SCENES)
    ap.add_argument("--size", type=int, default=96)
    ap.add_argument("--samples", type=int, default=256)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)

    import fourtex.preview.dof.bbuffer as bbuffer
    import fourtex.preview.stages.dof as stage
    from fourtex.analysis.metrics import rmse
    from fourtex.preview.dof.layers import build_abuffer, see_through_mask
    from fourtex.preview.pipeline import render
    from fourtex.preview.scene import load_scene

    def with_cam(sc, **keys):
        return dataclasses.replace(sc, camera=dataclasses.replace(sc.camera, extra={**sc.camera.extra, **keys}))

    sigma0 = bbuffer.DISK_SIGMA
    out = {}
    for path in args.scenes:
        sc = load_scene(path, size=(args.size, args.size))
        ref = render(with_cam(sc, dof="reference", dof_samples=args.samples), progress=False)
        conv = ref.data["dof"]["convergence"]
        layered = render(with_cam(sc, dof="layered", dof_layers=8), progress=False)
        mask = see_through_mask(layered.data["dof"]["abuffer"])
        res = {"reference_error": conv.rms_error, "mask_pixels": int(mask.sum()), "rows": {}}
        print(f"\n{path.name} {args.size}x{args.size}: reference {conv.samples} rays/pixel, estimated error "
              f"{conv.rms_error:.5f}; mask {int(mask.sum())} pixels")
        rows = [("gather", {"dof": "gather"}, {})]
        rows += [(f"layered {k} {o}", {"dof": "layered", "dof_layers": k, "dof_order": o}, {})
                 for k in (1, 2, 4, 8) for o in ("depth", "thesis")]
        rows += [("layered 4 depth, no culling", {"dof": "layered", "dof_layers": 4}, {"cull": False}),
                 ("layered 4 depth, sigma = R/2", {"dof": "layered", "dof_layers": 4}, {"sigma": 0.5})]
        for label, keys, patch in rows:
            if "cull" in patch:
                stage.build_abuffer = functools.partial(build_abuffer, cull=False)
            if "sigma" in patch:
                bbuffer.DISK_SIGMA = patch["sigma"]
            try:
                r = render(with_cam(sc, **keys), progress=False)
            finally:
                stage.build_abuffer = build_abuffer
                bbuffer.DISK_SIGMA = sigma0
            e = rmse(r.image, ref.image)
            em = rmse(r.image, ref.image, mask=mask) if mask.any() else math.nan
            ab = r.data["dof"].get("abuffer")
            frags = ab.stats["fragments"] if ab is not None else None
            res["rows"][label] = {"rmse": e, "rmse_mask": em, "fragments": frags}
            print(f"  {label:<30s} RMSE {e:.5f}  mask {em:.5f}  fragments {frags}")
        out[path.name] = res
    if args.json:
        args.json.write_text(json.dumps(out, indent=2, allow_nan=True) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
