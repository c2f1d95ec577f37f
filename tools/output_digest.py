#!/usr/bin/env python3
"""Digest of everything fourtex writes, to prove a refactor changed no output.

Runs the installed ``fourtex`` command on the bundled samples -- bundles, SBM
files, renders of every sample scene with every filter and bump method, compare
and approximate reports, spectra, reconstructions -- and records a SHA-256 per
output file. JSON outputs are hashed after dropping wall-clock fields (seconds,
timings, the load average), so only the numbers that must not change are compared.
Markdown, report pages and plots that print timings are not hashed; the compare
reports' heat maps and frames are.

Usage::

    python tools/output_digest.py --write tools/output_digest.json   # before
    python tools/output_digest.py --check tools/output_digest.json   # after

``--preprocess-args "--storage float"`` adds options to every ``fourtex preprocess`` it
runs: issue 21 checked with it that float storage still writes the bundles before it.

The stored digest is a snapshot: a change that alters outputs on purpose (a
numerical fix) regenerates it in the same commit and says so.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from fourtex.sampling.filters import FILTERS as REGISTRY
from fourtex.sampling.filters import filter_names, get_filter

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT / "samples"
# Every CPU filter the registry holds renders the digest's scenes, so a new filter is covered
# (and moves the digest) by registering it; the GL filters depend on the machine's driver.
FILTERS = tuple(n for n in filter_names() if REGISTRY.is_loaded(n) and get_filter(n).backend == "cpu")
BUMP_METHODS = ("sbm", "toksvig", "average", "reference")
RENDER_SIZE = "40x40"
# Keys whose values are wall-clock measurements (or the machine's load while measuring), not outputs.
TIMING_KEY = re.compile(r"(^|_)(seconds|timings?|time|times|elapsed|setup_seconds|median_seconds)($|_)"
                        r"|^load_average$")
# A manifest's seal: the SHA-256 of the manifest's own text, which holds the sources' absolute
# paths, so it differs between checkouts. The rest of the manifest is digested with the paths
# normalised, and tests/formats prove the seal matches its manifest, so nothing is lost.
SELF_DIGEST_KEYS = {"manifest_sha256"}
# Keys that carry the temporary folder of this run.
PATH_KEYS = {"path", "bundle", "source", "output", "input", "tx", "image", "scene", "out", "out_dir"}


#: Options added to every ``fourtex preprocess`` (``--preprocess-args``).
PREPROCESS_ARGS: list = []


def run(args, cwd):
    if args[0] == "preprocess":
        args = [*args, *PREPROCESS_ARGS]
    proc = subprocess.run(["fourtex", *args], cwd=cwd, capture_output=True, text=True)
    if proc.returncode not in (0,):
        raise SystemExit(f"fourtex {' '.join(args)} exited {proc.returncode}:\n{proc.stderr}")
    return proc


def _strip(doc, tmp: str):
    if isinstance(doc, dict):
        return {k: _strip(v, tmp) for k, v in doc.items()
                if not TIMING_KEY.search(str(k)) and k not in SELF_DIGEST_KEYS}
    if isinstance(doc, list):
        return [_strip(v, tmp) for v in doc]
    if isinstance(doc, str):
        return doc.replace(tmp, "<tmp>").replace(str(ROOT), "<root>")
    if isinstance(doc, float) and doc != doc:
        return "nan"
    return doc


def digest_file(path: Path, tmp: str) -> str | None:
    name = path.name
    in_compare = path.parent.name.startswith("compare")
    plot = in_compare and path.suffix == ".png" and not re.match(r"(error|frame)_\d", name)
    if path.suffix in (".md", ".html") or plot:
        return None  # tables, pages and plots that print or plot timings
    if path.suffix == ".json":
        doc = _strip(json.loads(path.read_text()), tmp)
        data = json.dumps(doc, sort_keys=True).encode()
    elif path.suffix == ".txt" and "sbm" in name:
        data = path.read_bytes().replace(tmp.encode(), b"<tmp>").replace(str(ROOT).encode(), b"<root>")
    else:
        data = path.read_bytes()
    return hashlib.sha256(data).hexdigest()


def scene_variant(src: Path, dst: Path, bump: str | None = None) -> Path:
    """A copy of a sample scene with absolute sample paths (and another bump method)."""
    text = src.read_text().replace('"../', f'"{SAMPLES}/')
    if bump is not None:
        text = re.sub(r'^bump = "\w+"', f'bump = "{bump}"', text, flags=re.M)
    dst.write_text(text)
    return dst


def produce(work: Path) -> None:
    w = str(work)
    tex = SAMPLES / "textures"
    run(["preprocess", str(tex), "-o", "bundles", "-j", "1", "-q", "--report", "bundles/report.json"], w)
    run(["preprocess", str(tex / "brick.png"), str(tex / "stripes.png") if (tex / "stripes.png").exists()
         else str(tex / "hex.png"), "-o", "bundles_k0", "-j", "1", "-q", "--fourier-from-level", "0",
         "--rank", "magnitude", "--angles", "3", "--frequencies", "16", "--harshness", "0.65",
         "--compression", "none"], w)
    run(["preprocess", str(tex / "rock_383x191.png"), "-o", "bundles_direct", "-j", "1", "-q",
         "--dft", "direct", "--frequencies", "8"], w)
    run(["preprocess", str(SAMPLES / "normals"), "-o", "bundles_normals", "-j", "1", "-q"], w)
    run(["sbm", str(SAMPLES / "normals"), "-o", "sbm_auto", "--text", "--quiet", "--report", "sbm_auto/report.json"], w)
    run(["sbm", str(SAMPLES / "normals" / "reeded_normal.png"), "-o", "sbm_k4", "--vectors", "4", "--quiet",
         "--seed", "7"], w)
    run(["reconstruct", "bundles/brick.ftex", "--level", "3", "-o", "reconstruct/brick_L3.exr"], w)
    run(["spectrum", str(tex / "fence.png"), "-o", "spectrum_fence", "-q"], w)
    run(["approximate", str(tex / "brick.png"), "-o", "approximate_brick", "--frequencies", "10,100,1000"], w)
    scenes = work / "scenes"
    scenes.mkdir()
    for src in sorted((SAMPLES / "scenes").glob("*.toml")):
        if src.stem.startswith("bump"):
            for method in BUMP_METHODS:
                sc = scene_variant(src, scenes / f"{src.stem}_{method}.toml", method)
                run(["render-preview", str(sc), "-o", f"renders/{sc.stem}.exr", "--size", RENDER_SIZE], w)
        else:
            sc = scene_variant(src, scenes / src.name)
            for f in FILTERS:
                run(["render-preview", str(sc), "-o", f"renders/{src.stem}_{f}.exr", "--size", RENDER_SIZE,
                     "--filter", f], w)
            run(["render-preview", str(sc), "-o", f"renders/{src.stem}_fourier_f32.exr", "--size", RENDER_SIZE,
                 "--filter", "fourier", "--precision", "float32", "--frequencies", "16"], w)
    run(["compare", str(scenes / "slope.toml"), "-o", "compare_slope", "--quick", "--size", "32x32"], w)
    run(["compare", str(scenes / "bump_grid_sbm.toml"), "-o", "compare_bump", "--quick", "--size", "20x20"], w)


def collect(work: Path) -> dict:
    out = {}
    for p in sorted(work.rglob("*")):
        if p.is_file() and "scenes" not in p.relative_to(work).parts[:1]:
            d = digest_file(p, str(work))
            if d is not None:
                out[str(p.relative_to(work))] = d
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", type=Path, help="write the digest here")
    g.add_argument("--check", type=Path, help="compare with this stored digest")
    ap.add_argument("--keep", type=Path, help="keep the outputs in this folder")
    ap.add_argument("--preprocess-args", default="", help="options added to every fourtex preprocess")
    a = ap.parse_args()
    PREPROCESS_ARGS.extend(a.preprocess_args.split())
    tmp = Path(tempfile.mkdtemp(prefix="fourtex-digest-"))
    work = tmp / "w"
    work.mkdir()
    try:
        produce(work)
        got = collect(work)
        if a.keep:
            shutil.copytree(work, a.keep, dirs_exist_ok=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if a.write:
        a.write.write_text(json.dumps(got, indent=1, sort_keys=True) + "\n")
        print(f"{len(got)} outputs digested -> {a.write}")
        return 0
    want = json.loads(a.check.read_text())
    bad = sorted(k for k in set(want) | set(got) if want.get(k) != got.get(k))
    for k in bad:
        state = "missing" if k not in got else "new" if k not in want else "changed"
        print(f"{state}: {k}")
    print(f"{len(got)} outputs, {len(bad)} differ from {a.check}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
