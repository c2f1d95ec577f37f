"""Benchmark: SBM learning choices (neighbourhood, learning set, ...) against the converged bump reference.

For each scene -- samples/scenes/bump_reeded.toml, bump_grid.toml and a **held-out**
one, the grid scene's plate with a bricks normal map made here (`make_bricks`: running
bond, rounded mortar joints, a tilt per brick and fine noise; not a sample map, so no
choice was tuned on it) -- the converged reference renders the central ``--crop``
pixels once (same footprints as the full frame, docs/bump-reference.md), then every
learning variant (a JSON object of :class:`fourtex.core.params.SBMParams` fields)
learns the pyramid in memory and SBM renders the crop at k = 1, 2, 4, 8, 16 and auto.
Printed: the RMSE of each row over the plate pixels, the reference's noise floor, and
the CPU seconds the variant's learning took (a 256² map).

    python benchmarks/sbm_learning.py [--crop 64] [--cache DIR] [VARIANT ...]

    python benchmarks/sbm_learning.py '{}' '{"neighbourhood": 0.0}' '{"learn_from": "texels"}'
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
KS = (1, 2, 4, 8, 16, "auto")


def make_bricks(path: Path, size: int = 256, seed: int = 24) -> None:
    """A held-out normal map: running-bond bricks 32 x 16 texels, mortar joints 4 texels
    wide with a rounded (quarter-circle) profile, a random tilt per brick (up to 6
    degrees) and fine surface noise (heights of 0.15 texel), 8-bit, tiling."""
    from PIL import Image

    from fourtex.bump.normals import encode_normals, height_to_normals

    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:size, 0:size] + 0.5
    bw, bh, joint = 32.0, 16.0, 4.0
    row = np.floor(y / bh)
    xs = x + (row % 2) * bw / 2
    col = np.floor(xs / bw)
    # Distance to the nearest joint centre line, in texels.
    dx = np.minimum(xs % bw, bw - xs % bw)
    dy = np.minimum(y % bh, bh - y % bh)
    d = np.minimum(dx, dy)
    r = joint / 2 + 2.0   # the rounded edge reaches 2 texels into the brick
    edge = np.clip((r - d) / r, 0.0, 1.0)
    height = 2.0 * (np.sqrt(np.maximum(0.0, 1.0 - edge ** 2)) - 1.0)   # 0 on the face, -2 in the joint
    nb = int(size / bw) + 2
    tilt = rng.normal(scale=0.05, size=(int(size / bh) + 1, nb, 2))
    ri, ci = row.astype(int), (col % nb).astype(int)
    height += tilt[ri, ci, 0] * (xs % bw - bw / 2) + tilt[ri, ci, 1] * (y % bh - bh / 2)
    f = np.fft.fftfreq(size)
    fr = np.hypot(f[:, None], f[None, :])
    fr[0, 0] = 1.0
    noise = np.fft.ifft2(fr ** -1.5 * (rng.standard_normal((size, size)) + 1j * rng.standard_normal((size, size)))).real
    height += 0.15 * noise / noise.std()
    n = height_to_normals(height, 1.0)
    Image.fromarray(np.rint(encode_normals(n) * 255).astype(np.uint8), "RGB").save(path)


def scenes(tmp: Path) -> dict:
    from fourtex.preview.scene import load_scene, loads_scene

    out = {"reeded": load_scene(ROOT / "samples/scenes/bump_reeded.toml"),
           "grid": load_scene(ROOT / "samples/scenes/bump_grid.toml")}
    bricks = tmp / "bricks_normal.png"
    make_bricks(bricks)
    text = (ROOT / "samples/scenes/bump_grid.toml").read_text(encoding="utf-8")
    text = text.replace('"../normals/grid_normal.png"', f'"{bricks.as_posix()}"')
    text = text.replace('"../env/sky.exr"', f'"{(ROOT / "samples/env/sky.exr").as_posix()}"')
    out["bricks (held out)"] = loads_scene(text, base_dir=ROOT / "samples/scenes")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("variants", nargs="*", default=["{}"])
    ap.add_argument("--crop", type=int, default=64)
    ap.add_argument("--cache", type=Path, default=None, help="keep the reference crops here (reused when present)")
    args = ap.parse_args(argv)

    from fourtex.analysis.bump_compare import crop_scene, with_bump
    from fourtex.bump.normalmap import _pack
    from fourtex.bump.sbm import sbm_pyramid
    from fourtex.core.params import SBMParams
    from fourtex.preview.pipeline import render

    variants = [json.loads(v) for v in args.variants]
    warnings.simplefilter("ignore")
    with tempfile.TemporaryDirectory() as tmp:
        for name, sc in scenes(Path(tmp)).items():
            sc = crop_scene(sc, args.crop)
            obj = next(o for o in sc.objects if "normal_map" in o.extra)
            key = f"{name.split()[0]}_{args.crop}"
            cached = args.cache / f"{key}.npz" if args.cache else None
            if cached is not None and cached.is_file():
                z = np.load(cached)
                ref, mask, floor = z["ref"], z["mask"], float(z["floor"])
            else:
                r = render(with_bump(sc, "reference"), progress=False)
                rep = r.data["bump_reference"][obj.index][1]
                ref, mask = r.image, (r.obj == obj.index) & r.valid
                floor = float(np.max(obj.color)) * float(np.sqrt(np.mean(rep.error ** 2)))
                if cached is not None:
                    cached.parent.mkdir(parents=True, exist_ok=True)
                    np.savez_compressed(cached, ref=ref, mask=mask, floor=floor)
            nm = obj.extra["normal_map"]
            normals = nm.normals(1.0)
            print(f"{name}: {int(mask.sum())} plate pixels, noise floor {floor:.4f}; rows k = "
                  + " / ".join(map(str, KS)))
            for var in variants:
                row, cpu = [], 0.0
                for k in KS:
                    params = SBMParams.from_dict({**var, "vectors": k})
                    c = time.process_time()
                    levels = sbm_pyramid(normals, params=params).levels
                    cpu += time.process_time() - c
                    nm._cache[("sbm", k, 1.0)] = _pack(levels)
                    img = render(with_bump(sc, "sbm", k), progress=False).image
                    row.append(float(np.sqrt(np.mean((img - ref)[mask] ** 2))))
                    del nm._cache[("sbm", k, 1.0)]
                print(f"  {json.dumps(var):<60} " + " / ".join(f"{e:.4f}" for e in row)
                      + f"   (learning {cpu:.1f} s CPU)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
