"""Kernel speed of this tree against another fourtex tree, alternating, on one thread.

Usage::

    git -C . archive main | tar -x -C /tmp/fourtex-main     # the tree to compare against
    python benchmarks/kernels_ab.py /tmp/fourtex-main [--rows ROW,ROW] [--rounds 4] [--reps 3]

Each round runs one child process per tree (order alternating between rounds, so drift
in the machine's load falls on both), with ``NUMBA_NUM_THREADS=1`` and that tree first
on ``PYTHONPATH``. A child times every row ``--reps`` times after one untimed call
(numba compilation, pre-processing) and reports CPU time (``time.process_time``), which
other processes on a shared machine disturb less than wall time. The table gives each
tree's best time over all rounds, their ratio (this tree / other) and the ratio per round.

Rows: ``point``, ``trilinear``, ``ewa``, ``fourier``, ``reference`` (``:float32`` for the
float32 kernels) on the lookups of ``samples/scenes/slope.toml`` at 512x512 (the
reference on every 16th); ``bump:METHOD`` a render of ``samples/scenes/bump_grid.toml``
with that bump method (``bump:METHOD:phong`` under Phong shading, ``bump:METHOD:cap``
with ``bump_max_samples = 1024``); ``sbmlearn`` the SBM pyramid of a 256x256 noise map.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROWS = ("point,trilinear,trilinear:float32,ewa,ewa:float32,fourier,fourier:float32,reference,"
        "reference:float32,bump:sbm,bump:toksvig,bump:average,bump:sbm:phong,bump:reference:cap,sbmlearn")

CHILD = r'''
import json, sys, time, warnings
from pathlib import Path
import numba
numba.set_num_threads(1)
import numpy as np
import fourtex
from fourtex.bump.sbm import sbm_pyramid
from fourtex.preview.pipeline import render, trace_scene
from fourtex.preview.scene import load_scene
from fourtex.sampling.filters import get_filter

warnings.simplefilter("ignore")
root, rows, reps, tmp = Path(sys.argv[1]), sys.argv[2].split(","), int(sys.argv[3]), Path(sys.argv[4])
assert Path(fourtex.__file__).resolve().is_relative_to(root.resolve()), fourtex.__file__


def bump_scene(method, variant):
    txt = (root / "samples/scenes/bump_grid.toml").read_text().replace('"../', f'"{root}/samples/')
    if variant == "phong":
        txt = txt.replace('shading = "envmap"', 'shading = "phong"')
        txt = txt.replace(f'environment = "{root}/samples/env/sky.exr"', "")
    extra = "\nbump_max_samples = 1024" if variant == "cap" else ""
    txt = txt.replace('bump = "sbm"', f'bump = "{method}"{extra}')
    path = tmp / f"bump_{method}_{variant}.toml"
    path.write_text(txt)
    return load_scene(path)


lookups = None
res = {}
for row in rows:
    parts = row.split(":")
    if parts[0] == "bump":
        scene = bump_scene(parts[1], parts[2] if len(parts) > 2 else "")
        call = lambda: render(scene, progress=False)
    elif parts[0] == "sbmlearn":
        normals = np.random.default_rng(0).normal(0.0, 0.3, (256, 256, 3))
        normals[..., 2] = 1.0
        call = lambda: sbm_pyramid(normals)
    else:
        if lookups is None:
            scene = load_scene(root / "samples/scenes/slope.toml", size=(512, 512))
            lookups = [lk for lk in trace_scene(scene).lookups if len(lk)]
        fn = get_filter(parts[0])
        precision = parts[1] if len(parts) > 1 else "float64"
        step = 16 if parts[0] == "reference" else 1
        call = lambda: [fn(o.texture, o.s[::step], o.t[::step], o.J[::step], sigma=0.5, precision=precision)
                        for o in lookups]
    call()
    times = []
    for _ in range(reps):
        t0 = time.process_time()
        call()
        times.append(time.process_time() - t0)
    res[row] = min(times)
print("JSON" + json.dumps(res))
'''


def run_child(tree: Path, rows: str, reps: int, tmp: str) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), NUMBA_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-c", CHILD, str(tree), rows, str(reps), tmp], env=env,
                          capture_output=True, text=True, cwd=tmp)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("JSON")]
    if proc.returncode or not lines:
        sys.exit(f"child for {tree} failed:\n{proc.stderr[-3000:]}")
    return json.loads(lines[0][4:])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("other", type=Path, help="the other fourtex tree (a checkout or git archive)")
    ap.add_argument("--rows", default=ROWS)
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--reps", type=int, default=3)
    a = ap.parse_args(argv)
    trees = {"other": a.other.resolve(), "this": HERE.parent}
    got = {k: [] for k in trees}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(a.rounds):
            for k in (("other", "this") if r % 2 == 0 else ("this", "other")):
                got[k].append(run_child(trees[k], a.rows, a.reps, tmp))
            print(f"round {r + 1}/{a.rounds}, load average {os.getloadavg()[0]:.1f}", flush=True)
    print(f"{'row':22s} {'other s':>9s} {'this s':>9s} {'this/other':>10s}   per round")
    for row in got["other"][0]:
        o = min(d[row] for d in got["other"])
        t = min(d[row] for d in got["this"])
        per = " ".join(f"{y[row] / x[row]:.2f}" for x, y in zip(got["other"], got["this"], strict=True))
        print(f"{row:22s} {o:9.4f} {t:9.4f} {t / o:10.3f}   {per}")


if __name__ == "__main__":
    main()
