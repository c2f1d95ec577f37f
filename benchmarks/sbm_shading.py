"""Benchmark: the cost of each bump method in the preview renderer next to its RMSE.

For each bump scene (default: samples/scenes/bump_grid.toml and bump_reeded.toml at
their own 256x256 size) every method -- average, toksvig, sbm at k = 1, 2, 4, 8, 16, 32
and auto, and the shade-averaging reference -- renders the frame; the time is the median
over ``--repeat`` renders of the ``bump`` + ``lighting`` stages (numba compiled, normal
pyramids learned and environment levels built beforehand, so only shading is timed),
the RMSE/PSNR are against the converged reference over the bump-mapped pixels, whose
noise floor (RMS per-pixel error estimate, fourtex.bump.reference) is printed.

    python benchmarks/sbm_shading.py [--size 256] [--repeat 3] [--json out.json] [SCENE ...]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="*", type=Path,
                    default=[ROOT / "samples/scenes/bump_grid.toml", ROOT / "samples/scenes/bump_reeded.toml"])
    ap.add_argument("--size", type=int, default=None, help="square image size (default: the scene's)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)

    import fourtex.bump.shading  # noqa: F401 - registers the bump stages
    from fourtex.analysis.bump_compare import compare_bump_scene
    from fourtex.preview.scene import load_scene

    out = {"machine": {"cpus": os.cpu_count(), "python": platform.python_version()}, "scenes": {}}
    for path in args.scenes:
        sc = load_scene(path, size=None if args.size is None else (args.size, args.size))
        res = compare_bump_scene(sc, runs=args.repeat, frames=1, scales=())
        W, H = sc.size
        print(f"\n{path.name}  {W}x{H}, {res.rows[0].pixels} bump pixels, median of {args.repeat}")
        print(f"{'method':<12s} {'seconds':>9s} {'us/pixel':>9s} {'x average':>10s} {'RMSE':>9s} {'PSNR dB':>8s}")
        base = next(r.seconds for r in res.rows if r.label == "average")
        rows = []
        for r in res.rows:
            ps = "inf" if r.psnr == float("inf") else f"{r.psnr:.2f}"
            print(f"{r.label:<12s} {r.seconds:9.4f} {r.seconds / r.pixels * 1e6:9.2f} {r.seconds / base:10.1f} "
                  f"{r.rmse:9.5f} {ps:>8s}")
            rows.append({"label": r.label, "seconds": r.seconds, "run_seconds": r.run_seconds, "rmse": r.rmse,
                         "psnr": None if r.psnr == float("inf") else r.psnr, "pixels": r.pixels})
        ex = res.rows[0].extra
        if "noise_floor" in ex:
            print(f"reference noise floor {ex['noise_floor']:.4f} RMS (max {ex['max_error_estimate']:.3g}), "
                  f"{ex['unconverged']} unconverged pixel(s); RMSEs within {2 * ex['noise_floor']:.4f} are tied")
        out["scenes"][path.name] = {"size": [W, H], "rows": rows, "noise_floor": ex.get("noise_floor"),
                                    "unconverged": ex.get("unconverged")}
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
