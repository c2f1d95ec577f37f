"""The thesis's quantitative claims beside fourtex's measurements under both ground truths.

Usage: python benchmarks/claims.py [--size 128] [--frames 3] [-o docs/claims.md] [--quick]

Writes ``docs/claims.md`` (and prints it): each quantitative claim of the 2008 thesis
(the list issue 9 gives), the thesis's figure, our number against the bilinear and the
band-limited truth (docs/ground-truths.md), a verdict (confirmed, refuted or changed)
and the command that reproduces it. Everything is deterministic except timings; the
sizes are small so that the whole run takes minutes on 2 cores (``--size`` and
``--frames`` scale it up).

Criteria (the thesis gives none):

* memory: bytes of the float32 MIP pyramid and frequency image over the float32 original
  (``fourtex.formats.bundle.memory_report``); the n per bin that reaches 1.43x.
* appendix A: "indistinguishable" = PSNR >= 40 dB and "recognisable" = PSNR >= 20 dB,
  linear light, peak 1, on a 128x128 crop of brick; n counts real cosines, the thesis's
  5000 counts complex coefficients (5000 / 16384 = 30.5%).
* "frequencies needed to match other filters": the smallest n (entries used per bin) at
  which Fourier's RMSE on the slope plane is at most EWA's, per truth, on a 64x64
  version of the texture (box-downsampled), searched over 1..256 by bisection after a sweep.
* "aliases less than hardware anisotropic filtering": flicker (temporal standard deviation
  of the error over a sub-pixel pan) of Fourier n=64 against OpenImageIO's anisotropic
  lookups, per truth, on the stripes and slope scenes.
* "EWA keeps the most detail" / "EWA is the quality benchmark": EWA has the lowest RMSE
  of the filters (references excluded), per truth and scene.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

from fourtex.analysis.approximate import approximate
from fourtex.analysis.compare import RowSpec, compare_scene
from fourtex.core.levels import level_sizes
from fourtex.formats.bundle import memory_report
from fourtex.formats.gpu_layout import texels_per_frequency
from fourtex.io.images import read_image
from fourtex.preprocess.freqsets import bin_list
from fourtex.preview.scene import load_scene
from fourtex.sampling.texture import Texture

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
SCENES = ROOT / "samples" / "scenes"
TEXTURES = ROOT / "samples" / "textures"
TRUTHS = ("bilinear", "bandlimited")
CMD = "python benchmarks/claims.py"


def fmt(x, d=4):
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{d}g}"


# --------------------------------------------------------------------------- memory


def memory_claim() -> dict:
    """1.33x for a plain MIP pyramid, 1.43x with the Fourier sets; which n gives 1.43x."""
    w = h = 256
    c = 3
    shapes = [(hl, wl) for wl, hl in level_sizes(w, h)]
    tpf = texels_per_frequency(c)
    out = {}
    for K in (0, 1):
        nb = len(bin_list(len(shapes), angles=4, fourier_from_level=K))
        per_n = memory_report(shapes, (nb, tpf), c)["sets_multiple"]
        mip = memory_report(shapes, (nb, 0), c)["mip_multiple"]
        out[K] = {"bins": nb, "mip": mip, "n1": mip + per_n, "n64": mip + 64 * per_n,
                  "n_for_143": (1.43 - mip) / per_n}
    k1, k0 = out[1], out[0]
    return {
        "claim": "Memory: plain MIP 1.33x the texture, 1.43x with the Fourier sets (one frequency per bin)",
        "ours": (f"MIP pyramid {k1['mip']:.4f}x (256² RGB, float32 both). Sets at n entries per bin add "
                 f"{(k1['n1'] - k1['mip']):.4f}x per n: n = 1 gives {k1['n1']:.4f}x, the default n = 64 "
                 f"{k1['n64']:.3f}x; 1.43x is reached at n ≈ {k1['n_for_143']:.1f} ({k1['bins']} bins, K = 1) or "
                 f"n ≈ {k0['n_for_143']:.1f} ({k0['bins']} bins, K = 0, the thesis's scheme)"),
        "truths": "— (no truth involved)",
        "verdict": (f"1.33x confirmed ({k1['mip']:.4f}x: the series 1 + 1/4 + 1/16 + ... down to the 1x1 "
                    "level). 1.43x changed: one frequency per bin costs only "
                    f"{k1['n1']:.3f}x here; 1.43x corresponds to about {round(k1['n_for_143'])} frequencies per "
                    "bin with fourtex's bins (4 angle sectors, every sub-level), so the thesis's layout must "
                    "have had more or wider bins per frequency"),
        "command": f"`{CMD}` (claim 1); `fourtex inspect BUNDLE` prints a real bundle's multiples",
    }


# --------------------------------------------------------------------------- appendix A


def appendix_a_claim() -> dict:
    img = read_image(TEXTURES / "brick.png").pixels[:128, :128]
    counts = [100, 250, 2500, 5000]
    res = {r.requested: r for r in approximate(img, counts, keep_images=False)}
    # The thesis's 5000 of 16384 are complex coefficients: n real cosines hold about 2n.
    by_coef = min(res.values(), key=lambda r: abs(r.coefficients - 5000))
    lines = "; ".join(f"n = {n}: {res[n].coefficients} coefficients ({100 * res[n].coefficients / 16384:.1f}%), "
                      f"PSNR {res[n].psnr:.1f} dB" for n in counts)
    ok_5000 = by_coef.psnr >= 40
    ok_100 = res[100].psnr >= 20 and res[250].psnr >= 20
    return {
        "claim": "Appendix A: 5000 of 16384 frequencies (about 30%) look indistinguishable at 128x128; "
                 "100–250 stay recognisable",
        "ours": f"brick 128x128 crop, real cosines ranked by amplitude: {lines}",
        "truths": "— (reconstruction at texel centres, where both truths agree)",
        "verdict": (("confirmed" if ok_5000 else "refuted") + f" for 5000 coefficients (n = {by_coef.n}, "
                    f"PSNR {by_coef.psnr:.1f} dB {'>=' if ok_5000 else '<'} 40 dB); "
                    + ("confirmed" if ok_100 else "refuted") + f" for 100–250 (PSNR {res[100].psnr:.1f} and "
                    f"{res[250].psnr:.1f} dB {'>=' if ok_100 else '<'} 20 dB). The thesis's 30% counts complex "
                    f"coefficients: {by_coef.n} real cosines"),
        "command": "`fourtex approximate samples/textures/brick.png --crop 128x128 "
                   "--frequencies 100,250,2500,5000 -o approx`",
    }


# --------------------------------------------------------------------------- scenes


def small_texture_scene(scene_path: Path, texture: str, size: int, side: int = 64):
    """The scene with its texture replaced by a ``side`` x ``side`` box-downsampled copy."""
    scene = load_scene(scene_path, size=(size, size))
    src = read_image(TEXTURES / texture).pixels
    f = src.shape[0] // side
    small = src[: side * f, : side * f].reshape(side, f, side, f, -1).mean(axis=(1, 3))
    tex = Texture(small, name=f"{texture} {side}x{side}")
    objs = tuple(dataclasses.replace(o, texture=tex) if o.texture is not None else o for o in scene.objects)
    return dataclasses.replace(scene, objects=objs)


def fourier_rows(ns) -> list:
    return [RowSpec(f"fourier n={n}", "fourier", {"frequencies": int(n)}) for n in ns]


def frequencies_needed(scene, size, label) -> dict:
    """Smallest n with Fourier RMSE <= EWA RMSE, per truth (sweep, then bisection)."""
    sweep = [1, 2, 4, 8, 16, 32, 64, 128, 256]
    rows = compare_scene(scene, rows=[RowSpec("ewa", "ewa")] + fourier_rows(sweep), runs=1, frames=1)
    truth_rows = rows[:2]
    ewa = rows[2]
    four = {r.spec.options["frequencies"]: r for r in rows[3:]}
    out = {"ewa": {t: ewa.metric("rmse", t) for t in TRUTHS}, "texels": 64 * 64}
    extra_specs = {}
    for t in TRUTHS:
        target = ewa.metric("rmse", t)
        hits = [n for n in sweep if four[n].metric("rmse", t) <= target]
        if not hits:
            best = min(four, key=lambda n: four[n].metric("rmse", t))
            out[t] = {"n": None, "best_n": best, "best": four[best].metric("rmse", t)}
            continue
        hi = hits[0]
        lo = max([n for n in sweep if n < hi], default=0)
        # Bisection between the last miss and the first hit (the RMSE falls with n here).
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if mid not in extra_specs:
                r = compare_scene(scene, rows=fourier_rows([mid]), runs=1, frames=1,
                                  truths={"bandlimited": truth_rows[1].spec})
                extra_specs[mid] = r[2]
            if extra_specs[mid].metric("rmse", t) <= target:
                hi = mid
            else:
                lo = mid
        out[t] = {"n": hi, "rmse": (extra_specs.get(hi) or four[hi]).metric("rmse", t)}
    out["fourier"] = {n: {t: four[n].metric("rmse", t) for t in TRUTHS} for n in sweep}
    out["floor"] = {t: truth_rows[i].extra.get("noise_floor") for i, t in enumerate(TRUTHS)}
    out["label"] = label
    return out


def needed_claim(size) -> dict:
    res = [frequencies_needed(small_texture_scene(SCENES / "slope.toml", "brick.png", size), size, "brick"),
           frequencies_needed(small_texture_scene(SCENES / "slope.toml", "fence.png", size), size, "stripes (fence)")]
    thesis = {"brick": 74, "stripes (fence)": 20}
    parts, verdicts = [], []
    for r in res:
        bits = []
        for t in TRUTHS:
            v = r[t]
            if v["n"] is None:
                bits.append(f"{t}: never up to n = 256 (best n = {v['best_n']}: RMSE {fmt(v['best'])} vs EWA "
                            f"{fmt(r['ewa'][t])})")
            else:
                bits.append(f"{t}: n = {v['n']} ({100 * v['n'] / r['texels']:.2f}% of the texels; RMSE "
                            f"{fmt(v['rmse'])} vs EWA {fmt(r['ewa'][t])})")
        parts.append(f"{r['label']} 64²: " + "; ".join(bits))
        ns = [r[t]["n"] for t in TRUTHS]
        want = thesis[r["label"]]
        if all(n is None for n in ns):
            verdicts.append(f"{r['label']}: refuted (Fourier never matches EWA under either truth)")
        else:
            verdicts.append(f"{r['label']}: changed — thesis {want}, ours "
                            + " / ".join("never" if n is None else str(n) for n in ns) + " (bilinear / band-limited)")
    return {
        "claim": "A 64x64 brick needs about 74 frequencies (1.81%) and stripes 20 (0.49%) to match other filters",
        "ours": f"slope plane at {size}x{size} pixels; smallest n per bin with Fourier RMSE <= EWA's. "
                + ". ".join(parts),
        "truths": "per truth in the measurement",
        "verdict": "; ".join(verdicts),
        "command": f"`{CMD} --size {size}` (claim 3)",
        "detail": res,
    }


CORE_ROWS = [RowSpec("trilinear", "trilinear"), RowSpec("ewa", "ewa"),
             RowSpec("fourier n=64", "fourier", {"frequencies": 64}),
             RowSpec("fourier n=256", "fourier", {"frequencies": 256}),
             RowSpec("fourier spline", "fourier", {"scheme": "spline"}),
             RowSpec("oiio-aniso", "oiio-aniso", precision="float32")]


def scene_rows(name, size, frames):
    rows = compare_scene(load_scene(SCENES / f"{name}.toml", size=(size, size)), rows=CORE_ROWS, runs=1,
                         frames=frames)
    return {r.label: r for r in rows}


def aliasing_claim(runs: dict, frames) -> dict:
    bits, holds = [], {t: [] for t in TRUTHS}
    for name, by in runs.items():
        f, o = by["fourier n=64"], by["oiio-aniso"]
        vals = []
        for t in TRUTHS:
            a, b = f.metric("flicker", t), o.metric("flicker", t)
            holds[t].append(a < b)
            vals.append(f"{t} {fmt(a)} vs {fmt(b)}")
        bits.append(f"{name}: flicker Fourier n=64 vs oiio-aniso — " + ", ".join(vals))
    verdict = []
    for t in TRUTHS:
        n_ok = sum(holds[t])
        verdict.append(f"{t}: {'confirmed' if n_ok == len(holds[t]) else 'refuted' if n_ok == 0 else 'mixed'} "
                       f"({n_ok} of {len(holds[t])} scenes)")
    return {"claim": "Fourier aliases less than hardware anisotropic filtering",
            "ours": f"{frames} frames of a sub-pixel pan; " + ". ".join(bits),
            "truths": "per truth in the measurement", "verdict": "; ".join(verdict),
            "command": f"`{CMD} --frames {frames}` (claim 4); "
                       "also `fourtex compare samples/scenes/stripes.toml -o out`"}


def detail_claim(runs: dict) -> dict:
    bits, verdict = [], []
    for t in TRUTHS:
        wins = []
        for name, by in runs.items():
            plain = {k: r for k, r in by.items() if "truth" not in r.extra}
            best = min(plain.values(), key=lambda r: r.metric("rmse", t))
            f64 = plain["fourier n=64"].metric("rmse", t)
            e = plain["ewa"].metric("rmse", t)
            wins.append(best.label == "ewa")
            bits.append(f"{name} ({t}): best {best.label} {fmt(best.metric('rmse', t))}; EWA {fmt(e)}, "
                        f"Fourier n=64 {fmt(f64)} (EWA {f64 / e:.2g}x better)" if e > 0 else "")
        n_ok = sum(wins)
        verdict.append(f"{t}: {'confirmed' if n_ok == len(wins) else 'refuted' if n_ok == 0 else 'mixed'} "
                       f"({n_ok} of {len(wins)} scenes)")
    slope = runs.get("slope")
    if slope is not None:
        ratio = " / ".join(f"{slope['fourier n=64'].metric('rmse', t) / slope['ewa'].metric('rmse', t):.2g}x"
                           for t in TRUTHS)
        size = slope["ewa"].image.shape[0]
        verdict.append(f"README's 9x (Fourier n=64 / EWA RMSE on the slope, measured at 512²): {ratio} "
                       f"(bilinear / band-limited) at {size}² — rerun with `--size 512` for the README's size")
    return {"claim": "EWA keeps the most detail (EWA is the quality benchmark); README: EWA about 9x better "
                     "than Fourier n=64 on the slope",
            "ours": "; ".join(b for b in bits if b), "truths": "per truth in the measurement",
            "verdict": "; ".join(verdict), "command": f"`{CMD}` (claim 5)"}


def spline_claim(runs: dict, frames) -> dict:
    """Not a thesis claim: where issue 20's spline scheme (docs/spline.md) stands against EWA and the thesis scheme."""
    bits, beats, calmer = [], {t: [] for t in TRUTHS}, {t: [] for t in TRUTHS}
    for name, by in runs.items():
        sp, e, f = by["fourier spline"], by["ewa"], by["fourier n=64"]
        vals = []
        for t in TRUTHS:
            a, b, c = sp.metric("rmse", t), e.metric("rmse", t), f.metric("rmse", t)
            beats[t].append(a <= b)
            calmer[t].append(sp.metric("flicker", t) <= f.metric("flicker", t))
            vals.append(f"{t} {fmt(a)} vs EWA {fmt(b)} ({a / b:.2g}x) and Fourier n=64 {fmt(c)}, flicker "
                        f"{fmt(sp.metric('flicker', t))} vs n=64 {fmt(f.metric('flicker', t))}")
        bits.append(f"{name}: " + "; ".join(vals))
    verdict = [f"{t}: spline RMSE <= EWA's in {sum(beats[t])} of {len(beats[t])} scenes, flicker <= the thesis "
               f"scheme's in {sum(calmer[t])} of {len(calmer[t])}" for t in TRUTHS]
    return {"claim": "Issue 20 (not a thesis claim): the spline scheme against EWA and the thesis scheme",
            "ours": f"defaults, {frames} frames of pan. " + ". ".join(bits),
            "truths": "per truth in the measurement", "verdict": "; ".join(verdict),
            "command": f"`{CMD}` (claim 6); `python benchmarks/spline_table.py SCENE` for time and memory"}


def floors_line(runs: dict) -> str:
    out = []
    for name, by in runs.items():
        fl = [f"{t} {fmt(by[lab].extra.get('noise_floor'), 3)}" for t, lab in
              zip(TRUTHS, ("reference", "reference bandlimited"), strict=True)]
        out.append(f"{name}: " + ", ".join(fl))
    return "; ".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=128, help="pixels per side of every scene (default 128)")
    ap.add_argument("--frames", type=int, default=3, help="frames of the pan for flicker (default 3)")
    ap.add_argument("-o", "--output", type=Path, default=ROOT / "docs" / "claims.md")
    ap.add_argument("--quick", action="store_true", help="48 pixels, 2 frames (a smoke test)")
    a = ap.parse_args(argv)
    size, frames = (48, 2) if a.quick else (a.size, a.frames)
    t0 = time.perf_counter()
    claims = [memory_claim(), appendix_a_claim()]
    print("memory and appendix A done", file=sys.stderr)
    claims.append(needed_claim(size))
    print("frequencies needed done", file=sys.stderr)
    runs = {name: scene_rows(name, size, frames) for name in ("slope", "stripes", "zoneplate")}
    print("scenes done", file=sys.stderr)
    claims += [aliasing_claim({k: runs[k] for k in ("stripes", "slope")}, frames), detail_claim(runs),
               spline_claim(runs, frames)]
    wall = time.perf_counter() - t0
    lines = ["# The thesis's claims, measured", "",
             f"Produced by `{CMD}{' --quick' if a.quick else ''}` (scenes at {size}x{size} pixels, {frames} "
             f"frame(s) of pan; {wall:.0f} s on this machine). Each measurement is given against both ground "
             "truths of docs/ground-truths.md — **bilinear** (the `reference` filter's default: the texels' "
             "bilinear reconstruction under the Gaussian pixel filter) and **band-limited** (the trigonometric "
             "interpolant under the same Gaussian). Criteria where the thesis gives none are in the script's "
             "docstring. Regenerate after any change that alters outputs.", "",
             f"Noise floors (RMS reference error estimate, textured pixels): {floors_line(runs)}.", ""]
    for i, c in enumerate(claims, 1):
        lines += [f"## {i}. {c['claim']}", "", f"- **Ours**: {c['ours']}.", f"- **Truths**: {c['truths']}.",
                  f"- **Verdict**: {c['verdict']}.", f"- **Reproduce**: {c['command']}.", ""]
    lines += ["## Not measured", "",
              "- \"Fourier with bilinear shows no visible MIP level transitions, so trilinear is unnecessary\": "
              "fourtex's Fourier filter always blends two levels (trilinear part and both levels' terms); a "
              "bilinear-only variant is not implemented, so the claim is not tested here.", ""]
    text = "\n".join(lines)
    a.output.parent.mkdir(parents=True, exist_ok=True)
    a.output.write_text(text, encoding="utf-8")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
