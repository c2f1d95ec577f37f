"""The spline scheme on textures it was not tuned on, and ``auto`` against the best fixed setting.

Usage: python benchmarks/spline_auto.py [--textures text,rock_383x191,grass,metal,hex] [--views slope256,facing256]
       [--grid 0.6,0.8,1.0,1.2,1.4]

For every texture (from ``samples/textures``) and view (``slope256``, ``slope512``: the slope
scene's receding plane; ``facing256``: the zone-plate scene's plane, which faces the camera
at about 1:1), prints the band-limited RMSE (docs/ground-truths.md) of EWA, the thesis
scheme (n = 64), the spline scheme's defaults, ``auto`` (gamma0, gamma and lod_shift per
texture) and a grid of fixed ``gamma0`` (the field the views disagree on), then per texture
``auto`` over the best fixed ``gamma0`` of the grid, both as the geometric mean over the
views of the RMSE relative to EWA. The textures the scheme was tuned on are brick (slope),
fence (stripes) and the zone plate; the defaults are the same for every texture.
"""

from __future__ import annotations

import argparse
import math
import os
import re
from pathlib import Path

import numpy as np

from fourtex.preview.pipeline import trace_scene
from fourtex.preview.scene import loads_scene
from fourtex.sampling.filters import get_filter

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT / "samples" / "scenes"
TEXTURES = ROOT / "samples" / "textures"
VIEWS = {"slope256": ("slope.toml", 256), "slope512": ("slope.toml", 512), "facing256": ("zoneplate.toml", 256)}


def view(name: str, texture: str):
    """The scene of view ``name`` with ``texture`` (a file in samples/textures) on its plane."""
    file, size = VIEWS[name]
    text = (SCENES / file).read_text()
    text = re.sub(r'texture\s*=\s*"[^"]*"', f'texture = "{(TEXTURES / texture).as_posix()}"', text, count=1)
    text = re.sub(r'^filter\s*=.*$', "", text, flags=re.M)
    return loads_scene(text, base_dir=SCENES, size=(size, size))


def errors(scene, rows):
    """Band-limited RMSE of each row (label -> (filter, options)) on the scene's lookups."""
    tr = trace_scene(scene)
    objs = [lk for lk in tr.lookups if len(lk)]
    ref = np.concatenate([get_filter("reference")(o.texture, o.s, o.t, o.J, reconstruction="bandlimited")
                          for o in objs])
    out = {}
    for label, (name, opts) in rows.items():
        got = np.concatenate([get_filter(name)(o.texture, o.s, o.t, o.J, **opts) for o in objs])
        out[label] = float(np.sqrt(np.mean((got - ref) ** 2)))
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--textures", default="text,rock_383x191,grass,metal,hex")
    ap.add_argument("--views", default="slope256,facing256")
    ap.add_argument("--grid", default="0.6,0.8,1.0,1.2,1.4")
    args = ap.parse_args(argv)
    grid = [float(g) for g in args.grid.split(",")]
    rows = {"EWA": ("ewa", {}), "thesis n=64": ("fourier", {"frequencies": 64}),
            "spline": ("fourier", {"scheme": "spline"}),
            "spline auto": ("fourier", {"scheme": "spline", "gamma0": "auto", "gamma": "auto", "lod_shift": "auto"})}
    rows.update({f"gamma0={g:g}": ("fourier", {"scheme": "spline", "gamma0": g}) for g in grid})
    views = args.views.split(",")
    print(f"# load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; band-limited RMSE; x = over EWA")
    print("| texture | view | EWA | thesis n=64 | spline | x | auto | x | " + " | ".join(f"γ0={g:g}" for g in grid)
          + " |")
    print("|---|---|" + "---:|" * (6 + len(grid)))
    summary = []
    for tex in [t.strip() for t in args.textures.split(",") if t.strip()]:
        file = next(p.name for p in TEXTURES.iterdir() if p.stem == tex)
        rel = {k: [] for k in rows}
        for v in views:
            e = errors(view(v, file), rows)
            for k in rows:
                rel[k].append(e[k] / e["EWA"])
            print(f"| {tex} | {v} | {e['EWA']:.5f} | {e['thesis n=64']:.5f} | {e['spline']:.5f} | "
                  f"{e['spline'] / e['EWA']:.2f} | {e['spline auto']:.5f} | {e['spline auto'] / e['EWA']:.2f} | "
                  + " | ".join(f"{e[f'gamma0={g:g}']:.5f}" for g in grid) + " |")
        gm = {k: math.exp(np.mean(np.log(v))) for k, v in rel.items()}
        best = min(grid, key=lambda g: gm[f"gamma0={g:g}"])
        summary.append((tex, gm["spline"], gm["spline auto"], best, gm[f"gamma0={best:g}"]))
    print()
    print("| texture | spline x EWA | auto x EWA | best fixed γ0 | its x EWA | auto / best |")
    print("|---|---:|---:|---:|---:|---:|")
    for tex, d, a, g, b in summary:
        print(f"| {tex} | {d:.3f} | {a:.3f} | {g:g} | {b:.3f} | {a / b:.3f} |")


if __name__ == "__main__":
    main()
