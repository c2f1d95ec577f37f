"""Instructions per lookup of one filter call on the slope rows, counted by callgrind.

Usage: python benchmarks/instructions.py FILTER [--precision float32] [--opts JSON] [--step 8]
       python benchmarks/instructions.py --native MODE [--step 8]      (MODE trilinear | aniso)

Wall-clock time on a shared machine moves by 2x from run to run; the number of
instructions executed does not. The script runs itself under ``valgrind
--tool=callgrind --instr-atstart=no``, calls the filter twice untimed (numba
compilation, packing, pre-processing), then switches instrumentation on around
exactly one call through a two-function C helper (``CALLGRIND_START_INSTRUMENTATION``
/ ``STOP``, built here with ``gcc`` from valgrind's header) and prints the count
divided by the rows. ``--native`` counts the C++ OpenImageIO harness instead
(``benchmarks/oiio_native``): runs of 1 and 3 timed repeats, the difference / 2
(so its warm-up pass and start-up drop out).

Rows: the slope scene at 512x512, every ``--step``-th lookup (default 8: 25,856).
One thread (``numba.set_num_threads(1)``). Needs ``apt-get install -y valgrind gcc``.
Under valgrind numba compiles for the CPU valgrind reports (AVX2, not AVX-512), so
counts describe that code; use them for before/after comparisons, not as times.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numba

from fourtex.preview.pipeline import trace_scene
from fourtex.preview.scene import load_scene
from fourtex.sampling.filters import get_filter
from fourtex.sampling.oiio_peer import build_tx, oiio_arguments

HERE = Path(__file__).resolve().parent
BUILD = HERE / "oiio_native" / "build"
sys.path.insert(0, str(HERE / "oiio_native"))
import native  # noqa: E402  (benchmarks/oiio_native/native.py)

HELPER_C = """#include <valgrind/callgrind.h>
void cg_on(void) { CALLGRIND_ZERO_STATS; CALLGRIND_START_INSTRUMENTATION; }
void cg_off(void) { CALLGRIND_STOP_INSTRUMENTATION; }
"""


def _helper() -> Path:
    lib = BUILD / "libcgctl.so"
    if not lib.is_file():
        BUILD.mkdir(parents=True, exist_ok=True)
        src = BUILD / "cgctl.c"
        src.write_text(HELPER_C)
        subprocess.run(["gcc", "-O1", "-shared", "-fPIC", str(src), "-o", str(lib)], check=True)
    return lib


def _rows(step: int):
    scene = load_scene(HERE.parent / "samples" / "scenes" / "slope.toml", size=(512, 512))
    lk = [x for x in trace_scene(scene).lookups if len(x)][0]
    return lk.texture, lk.s[::step].copy(), lk.t[::step].copy(), lk.J[::step].copy(), float(scene.sigma)


def _child(a) -> None:
    numba.set_num_threads(1)
    tex, s, t, J, sigma = _rows(a.step)
    fn = get_filter(a.filter)
    opts = json.loads(a.opts)
    for _ in range(2):
        fn(tex, s, t, J, sigma=sigma, precision=a.precision, **opts)
    lib = ctypes.CDLL(str(_helper()))
    lib.cg_on()
    fn(tex, s, t, J, sigma=sigma, precision=a.precision, **opts)
    lib.cg_off()
    print(f"ROWS {len(s)}")


def _collected(stderr: str) -> int:
    m = re.search(r"Collected\s*:\s*([\d,]+)", stderr)
    if not m:
        raise SystemExit(f"no callgrind count in:\n{stderr[-2000:]}")
    return int(m.group(1).replace(",", ""))


def _native(a) -> None:
    tex, s, t, J, sigma = _rows(a.step)
    H, W, C = tex.pixels.shape
    ok, args = oiio_arguments(s, t, J, W, H, sigma=sigma)
    with tempfile.TemporaryDirectory() as tmp:
        rows = Path(tmp) / "rows.bin"
        native.write_rows(rows, ok, args, C)
        counts = []
        for reps in (1, 3):
            p = subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null",
                                str(native.build()), str(rows), str(build_tx(tex)), a.native, "--repeats",
                                str(reps)], capture_output=True, text=True)
            counts.append(_collected(p.stderr))
    per = (counts[1] - counts[0]) / 2 / len(s)
    print(f"native {a.native}: {per:.0f} instructions/lookup ({len(s)} rows)")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("filter", nargs="?", default="trilinear")
    ap.add_argument("--precision", default="float64")
    ap.add_argument("--opts", default="{}", help='filter options as JSON, e.g. \'{"frequencies": 64}\'')
    ap.add_argument("--step", type=int, default=8)
    ap.add_argument("--native", choices=("trilinear", "aniso", "bilinear"))
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.native:
        _native(a)
        return
    if a.child:
        _child(a)
        return
    _helper()
    cmd = ["valgrind", "--tool=callgrind", "--instr-atstart=no", "--callgrind-out-file=/dev/null",
           sys.executable, __file__, a.filter, "--precision", a.precision, "--opts", a.opts,
           "--step", str(a.step), "--child"]
    p = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, PYTHONHASHSEED="0"))
    m = re.search(r"ROWS (\d+)", p.stdout)
    if p.returncode != 0 or not m:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{p.stdout[-2000:]}\n{p.stderr[-2000:]}")
    n = int(m.group(1))
    print(f"{a.filter} {a.precision} {a.opts}: {_collected(p.stderr) / n:.0f} instructions/lookup ({n} rows)")


if __name__ == "__main__":
    main()
