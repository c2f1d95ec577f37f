"""What bump accuracy costs in time: every bump method against the shade-averaging reference.

:func:`fourtex.analysis.compare.compare_scene` times texture filters over texture lookups; bump
shading needs the whole shading pipeline (normal pyramids, tangent frames, the lighting
model), so bump scenes are compared here with the same metrics, table, contact sheet
and Pareto plot (:func:`fourtex.analysis.compare.write_report`), plus two sweeps in the spirit of
the thesis's figures 177-178:

* rows: ``average``, ``toksvig``, ``sbm k=1, 2, 4, 8, 16, 32``, ``sbm auto``, ``sbm auto iso``
  (the thesis's isotropic lobes, ``bump_taps = 1``) and the
  ``reference`` (every object with a normal map switched to the row's method);
  ``seconds`` is the median over ``runs`` of the ``bump`` + ``lighting`` stage times of
  the full-size frame (geometry and compositing are shared and not counted);
  ``rmse`` / ``psnr`` / ``max_error`` over the bump-mapped pixels, ``flicker`` over
  ``frames`` frames of the sub-pixel pan. The reference is the converged one
  (:mod:`fourtex.bump.reference`): its RMS per-pixel error estimate is the **noise
  floor** (printed, in ``results.md`` and ``results_meta.json``), and rows whose RMSEs
  differ by less than twice it are marked ``≈`` (docs/ground-truths.md);
* ``error_vs_k.png``: RMSE and seconds of SBM versus k, with average and Toksvig as
  horizontal lines;
* ``error_vs_scale.png``: RMSE and seconds of each swept method versus the scale (the
  normal maps' ``uv_scale``, pattern repeats per surface) in :data:`SCALES`, rendered on
  the central ``crop`` x ``crop`` pixels of the scene at its own resolution (the same
  footprints as the full frame; the reference's cost grows with scale^2, not with pixels).

Extra files: ``bump_sweeps.json`` and ``bump_sweeps.md``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from fourtex.analysis.compare import RowSpec, check_counts, measured_row, write_report
from fourtex.analysis.metrics import rmse
from fourtex.analysis.report_files import save_figure, style_sweep_axes, write_json
from fourtex.analysis.suites import SUITES, Suite
from fourtex.bump.reference import QUICK_MAX_SAMPLES, QUICK_SAMPLE_PIXELS
from fourtex.bump.shading import BumpSampleCapWarning
from fourtex.core.errors import FourtexError
from fourtex.io.atomic import atomic_path
from fourtex.preview.pipeline import pan_shift, render

__all__ = ["K_SWEEP", "SCALES", "QUICK_SCALES", "QUICK_REFERENCE", "BumpRow", "BumpComparison", "is_bump_scene", "bump_rows",
           "with_bump", "crop_scene", "compare_bump_scene", "write_bump_report"]

#: SBM exemplar counts swept (the thesis's hardware went to 32).
K_SWEEP = (1, 2, 4, 8, 16, 32)
#: Pattern repeats per surface swept (thesis appendix F: 1 to 32); ``quick`` uses QUICK_SCALES.
SCALES = (1, 2, 4, 8, 16, 32)
QUICK_SCALES = (1, 4, 16)
#: ``quick``'s reference (unless the scene sets the key): the converged reference at its
#: default tolerance on a lattice of about QUICK_SAMPLE_PIXELS pixels of the frame
#: (:func:`fourtex.bump.reference.reference_sample`; the scale sweep's crop: a quarter of
#: that), capped at QUICK_MAX_SAMPLES; every row is measured on those pixels, and the
#: report says so (the reference row's ``reference_cost``).
QUICK_REFERENCE = {"bump_reference_sample": QUICK_SAMPLE_PIXELS, "bump_max_samples": QUICK_MAX_SAMPLES}


@dataclass(frozen=True)
class BumpRow:
    """One bump row: a label, the method and its SBM vectors (None: not SBM / the map's default)."""

    label: str
    method: str
    vectors: object = None
    sweeps: tuple = ()
    taps: int | None = None   # SBM shading taps (None: the scene's ``bump_taps``)

    def spec(self) -> RowSpec:
        opts = {"bump": self.method}
        if self.vectors is not None:
            opts["vectors"] = self.vectors
        if self.taps is not None:
            opts["bump_taps"] = self.taps
        return RowSpec(self.label, f"bump-{self.method}", opts, "float64", self.sweeps)


REFERENCE = BumpRow("reference", "reference", None, ("reference",))


def bump_rows(*, quick: bool = False) -> list[BumpRow]:
    """The standard rows (without the reference): average, toksvig, sbm at every k, sbm auto."""
    ks = (1, 4, 16) if quick else K_SWEEP
    rows = [BumpRow("average", "average", None, ("baseline", "scale")),
            BumpRow("toksvig", "toksvig", None, ("baseline", "scale"))]
    rows += [BumpRow(f"sbm k={k}", "sbm", k, ("k",) + (("scale",) if k in (4, 16) else ())) for k in ks]
    rows.append(BumpRow("sbm auto", "sbm", "auto", ("scale",)))
    # The thesis's own model: every lobe isotropic (one spread per group).
    rows.append(BumpRow("sbm auto iso", "sbm", "auto", ("scale",), taps=1))
    return rows


@dataclass
class BumpComparison:
    """Rows (reference first) and the two sweeps."""

    rows: list
    k_sweep: list = field(default_factory=list)       # dicts: k, rmse, seconds
    scale_sweep: list = field(default_factory=list)   # dicts: scale, label, rmse, seconds
    crop: int = 0


def is_bump_scene(scene) -> bool:
    """Whether some object has a normal map (the `fourtex compare` switch)."""
    return any("normal_map" in o.extra for o in scene.objects)


def with_bump(scene, method: str, vectors=None, scale=None, taps=None):
    """The scene with every normal-mapped object using ``method`` (and ``vectors``, ``uv_scale``, ``bump_taps``)."""
    objs = []
    for o in scene.objects:
        if "normal_map" in o.extra:
            extra = {**o.extra, "bump": method}
            if vectors is not None:
                extra["vectors"] = vectors
            if taps is not None:
                extra["bump_taps"] = taps
            prim = o.primitive
            if scale is not None:
                prim = dataclasses.replace(prim, uv_scale=np.array([float(scale), float(scale)]))
            o = dataclasses.replace(o, extra=extra, primitive=prim)
        objs.append(o)
    return dataclasses.replace(scene, objects=tuple(objs))


def crop_scene(scene, n: int):
    """The central ``n x n`` pixels of the scene at its own resolution (narrower fov, same footprints)."""
    W, H = scene.camera.size
    n = int(n)
    if n < 1:
        raise ValueError(f"crop must be >= 1 pixel, got {n}")
    nw, nh = min(n, W), min(n, H)
    fov = 2 * math.degrees(math.atan(math.tan(math.radians(scene.camera.fov) / 2) * nh / H))
    return dataclasses.replace(scene, camera=dataclasses.replace(scene.camera, fov=fov, size=(nw, nh)))


def _shade_seconds(result) -> float:
    return float(sum(s for n, s in result.stats.stages if n in ("bump", "lighting")))


def _mask(result, scene):
    """The bump-mapped pixels of a render; of a reference render, those it converged
    (a sampled reference, ``bump_reference_sample``, shades a lattice of them)."""
    ids = [o.index for o in scene.objects if "normal_map" in o.extra]
    m = np.isin(result.obj, ids) & result.valid
    reports = result.data.get("bump_reference") or {}
    if reports:
        shaded = np.zeros(m.size, bool)
        for idx, _rep in reports.values():
            shaded[idx] = True
        m &= shaded.reshape(m.shape)
    return m


def compare_bump_scene(scene, *, rows=None, runs: int = 3, frames: int = 4, size=None, quick: bool = False,
                       scales=None, crop: int = 64, pan=(1.0, 1.0), progress: bool | None = False) -> BumpComparison:
    """Measure every bump row against the reference (see the module docstring).

    Parameters
    ----------
    scene : Scene
        Some object must have a ``normal_map``.
    rows : list of BumpRow, optional
        Default :func:`bump_rows` (``quick``: k in 1, 4, 16 only).
    runs, frames : int
        Timed renders per row (median) and frames of the sub-pixel pan for flicker.
    size : (W, H), optional
        Image size override for the rows (the scale sweep always uses the scene's own
        resolution, on its central ``crop`` x ``crop`` pixels).
    quick : bool
        Fewer rows and scales (QUICK_SCALES), and the reference (hence every row) on a
        lattice of pixels (QUICK_REFERENCE).
    scales : sequence of float, optional
        Scales swept (default SCALES, or QUICK_SCALES with ``quick``); ``()`` skips the sweep.
    crop : int
        Side of the central crop the scale sweep renders.

    Raises
    ------
    FourtexError
        No object has a normal map, or none is in view.
    """
    runs, frames = check_counts(runs, frames)
    if not is_bump_scene(scene):
        raise FourtexError("no object has a normal_map: nothing to compare",
                           str(scene.path) if scene.path else "scene")
    scales = (QUICK_SCALES if quick else SCALES) if scales is None else tuple(scales)
    full = scene
    if size is not None:
        scene = scene.with_size(size)
    specs = [REFERENCE] + list(bump_rows(quick=quick) if rows is None else rows)
    ref_scene = _quick_reference(scene) if quick else scene
    shifts = [pan_shift(f, frames, pan) for f in range(frames)]
    total = sum((1 if r is REFERENCE else runs) + frames - 1 for r in specs)
    bar = None
    if progress is not False:
        bar = tqdm(total=total, desc="bump compare", disable=None if progress is None else False, leave=False)
    out, ref_frames, mask0, pan_mask = [], None, None, None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", BumpSampleCapWarning)
            for spec in specs:
                times, imgs, masks, refs = _render_row(ref_scene if spec is REFERENCE else scene, spec,
                                                       1 if spec is REFERENCE else runs, shifts, bar)
                if mask0 is None:
                    mask0 = masks[0]
                    if not mask0.any():
                        raise FourtexError("no bump-mapped pixels in view: nothing to compare",
                                           str(scene.path) if scene.path else "scene")
                if ref_frames is None:
                    ref_frames = imgs
                    pan_mask = np.logical_and.reduce(masks)
                extra = _reference_extra(refs, ref_scene, mask0) if spec is REFERENCE else None
                out.append(measured_row(spec.spec(), times, imgs, ref_frames, mask0, pan_mask,
                                        pixels=int(mask0.sum()), extra=extra))
            k_sweep = [{"k": int(s.vectors), "rmse": r.rmse, "seconds": r.seconds}
                       for s, r in zip(specs, out) if s.method == "sbm" and isinstance(s.vectors, int)]
            small = crop_scene(full, crop)
            scale_sweep = _scale_sweep(small, [s for s in specs[1:] if "scale" in s.sweeps], scales,
                                       _quick_reference(small, 4) if quick else small) if scales else []
    finally:
        if bar is not None:
            bar.close()
    return BumpComparison(out, k_sweep, scale_sweep, int(crop))


def _render_row(scene, spec: BumpRow, runs: int, shifts, bar):
    """Warm up, time ``runs`` renders of frame 0, render the other pan frames.

    Returns ``(shading seconds per run, frames (F, H, W, C), bump masks per frame,
    frame 0's converged-reference reports)``.
    """
    sc = with_bump(scene, spec.method, spec.vectors, taps=spec.taps)
    render(sc, size=(2, 2), progress=False)  # warm-up: numba, pyramids, env levels
    times, r0 = [], None
    # The reference is the long work: its own progress bar shows under the suite's.
    progress = None if bar is not None and spec.method == "reference" else False
    for _ in range(runs):
        r0 = render(sc, progress=progress)
        times.append(_shade_seconds(r0))
        if bar is not None:
            bar.update(1)
    imgs, masks = [r0.image], [_mask(r0, sc)]
    for sh in shifts[1:]:
        r = render(sc, shift=sh, progress=progress)
        imgs.append(r.image)
        masks.append(_mask(r, sc))
        if bar is not None:
            bar.update(1)
    return times, np.stack(imgs), masks, (r0.data.get("bump_reference") or {}, r0.hits.obj.shape[0])


def _reference_extra(refs, scene, mask) -> dict:
    """The reference row's convergence report: noise floor (RMS per-pixel error estimate
    over the bump-mapped pixels), largest estimate and unconverged pixels.

    The estimate is of the reflected radiance; the frame multiplies it by the object's
    colour, so each pixel's estimate is scaled by its object's largest colour channel.
    """
    reports, n = refs
    if not reports:
        return {}
    err = np.zeros(n)
    unconverged = capped = samples = pixels = 0
    cpu = wall = 0.0
    tints = {o.index: float(np.max(o.color)) for o in scene.objects}
    for obj, (idx, rep) in reports.items():
        err[idx] = rep.error * tints.get(obj, 1.0)
        unconverged += int(rep.unconverged.sum())
        capped += int(rep.capped.sum())
        samples += rep.samples
        pixels += int(idx.size)
        cpu += rep.cpu_seconds
        wall += rep.wall_seconds
    e = err.reshape(mask.shape)[mask]
    tol = next(iter(reports.values()))[1].tolerance
    sampled = {o.extra.get("bump_reference_sample") for o in scene.objects if "normal_map" in o.extra} - {None}
    scope = (f"a lattice of {pixels} of the frame's bump-mapped pixels (bump_reference_sample = "
             f"{min(sampled)}); every row is measured on them") if sampled else "every bump-mapped pixel"
    return {"truth": "reference", "noise_floor": float(np.sqrt(np.mean(e ** 2))) if e.size else math.nan,
            "max_error_estimate": float(e.max()) if e.size else math.nan, "unconverged": unconverged,
            "reference_samples": {"capped": capped, "samples": samples, "tolerance": tol},
            "reference_cost": {"cpu_seconds": cpu, "wall_seconds": wall, "pixels": pixels, "scope": scope}}


def _quick_reference(scene, fewer: int = 1):
    """The scene with QUICK_REFERENCE's keys on every normal-mapped object that does not set
    them (``fewer``: sample that many times fewer pixels)."""
    keys = {**QUICK_REFERENCE, "bump_reference_sample": max(1, QUICK_SAMPLE_PIXELS // fewer)}
    return dataclasses.replace(scene, objects=tuple(
        dataclasses.replace(o, extra={**keys, **o.extra}) if "normal_map" in o.extra else o
        for o in scene.objects))


def _scale_sweep(small, swept: list, scales, ref_scene=None) -> list[dict]:
    """RMSE and seconds of the swept rows against the reference (rendered from ``ref_scene``,
    default ``small``) at each pattern scale (central crop)."""
    out = []
    ref_scene = small if ref_scene is None else ref_scene
    for scale in scales:
        ref_r = render(with_bump(ref_scene, "reference", scale=scale), progress=False)
        m = _mask(ref_r, small)
        out.append({"scale": float(scale), "label": "reference", "rmse": 0.0, "seconds": _shade_seconds(ref_r)})
        for s in swept:
            r = render(with_bump(small, s.method, s.vectors, scale=scale, taps=s.taps), progress=False)
            out.append({"scale": float(scale), "label": s.label,
                        "rmse": rmse(r.image, ref_r.image, mask=m) if m.any() else float("nan"),
                        "seconds": _shade_seconds(r)})
    return out


def _plots(result: BumpComparison, out: Path) -> list[Path]:
    import matplotlib  # deferred: matplotlib costs 0.5 s to import and only plots need it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt


    written = []
    by = {r.label: r for r in result.rows}
    if result.k_sweep:
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4), dpi=110)
        ks = [d["k"] for d in result.k_sweep]
        a1.plot(ks, [d["rmse"] for d in result.k_sweep], "o-", color="tab:orange", label="sbm")
        a2.plot(ks, [d["seconds"] for d in result.k_sweep], "o-", color="tab:orange", label="sbm")
        for lab, c in (("average", "tab:blue"), ("toksvig", "tab:green")):
            if lab in by:
                a1.axhline(by[lab].rmse, color=c, ls="--", label=lab)
                a2.axhline(by[lab].seconds, color=c, ls="--", label=lab)
        if "reference" in by:
            a2.axhline(by["reference"].seconds, color="black", ls=":", label="reference")
        _sweep_axes(a1, a2, "SBM vectors per texel k")
        a1.set_title("error versus k")
        a2.set_title("cost versus k")
        fig.tight_layout()
        written.append(save_figure(fig, out / "error_vs_k.png"))
    if result.scale_sweep:
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4), dpi=110)
        labels = list(dict.fromkeys(d["label"] for d in result.scale_sweep))
        for lab in labels:
            pts = [d for d in result.scale_sweep if d["label"] == lab]
            xs = [d["scale"] for d in pts]
            if lab != "reference":
                a1.plot(xs, [d["rmse"] for d in pts], "o-", label=lab)
            a2.plot(xs, [d["seconds"] for d in pts], "o-", label=lab, color="black" if lab == "reference" else None)
        _sweep_axes(a1, a2, "scale (pattern repeats per surface)")
        a2.set_yscale("log")
        a1.set_title(f"error versus scale ({result.crop}x{result.crop} centre crop)")
        a2.set_title("cost versus scale")
        fig.tight_layout()
        written.append(save_figure(fig, out / "error_vs_scale.png"))
    return written


def _sweep_axes(a_err, a_time, xlabel: str) -> None:
    """Common styling of the error / cost sweep plots (log2 x axis)."""
    style_sweep_axes(a_err, xlabel, "RMSE vs reference (linear)")
    style_sweep_axes(a_time, xlabel, "bump + lighting seconds")


def write_bump_report(result: BumpComparison, out_dir, *, scene_name: str = "", runs: int = 3,
                      frames: int = 4) -> list[Path]:
    """The compare report (:func:`fourtex.analysis.compare.write_report`) plus the sweep plots and tables."""
    out = Path(out_dir)
    written = write_report(result.rows, out, scene_name=scene_name, runs=runs, frames=frames)
    data = {"k_sweep": result.k_sweep, "scale_sweep": result.scale_sweep, "crop": result.crop}
    written.append(write_json(out / "bump_sweeps.json", data))
    lines = [f"# Bump sweeps: {scene_name}", "", "## SBM error versus k", "",
             "| k | RMSE | seconds |", "|---:|---:|---:|"]
    lines += [f"| {d['k']} | {d['rmse']:.5f} | {d['seconds']:.4f} |" for d in result.k_sweep]
    if result.scale_sweep:
        labels = list(dict.fromkeys(d["label"] for d in result.scale_sweep if d["label"] != "reference"))
        scales = list(dict.fromkeys(d["scale"] for d in result.scale_sweep))
        lines += ["", f"## RMSE versus scale (central {result.crop}x{result.crop} pixels)", "",
                  "| scale | " + " | ".join(labels) + " | reference s |",
                  "|---:|" + "---:|" * (len(labels) + 1)]
        for s in scales:
            row = {d["label"]: d for d in result.scale_sweep if d["scale"] == s}
            lines.append(f"| {s:g} | " + " | ".join(f"{row[lab]['rmse']:.5f}" for lab in labels)
                         + f" | {row['reference']['seconds']:.3f} |")
    p = out / "bump_sweeps.md"
    with atomic_path(p) as tmp:
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    written.append(p)
    written += _plots(result, out)
    return written


SUITES.register("bump", Suite("bump", 10, is_bump_scene, functools.partial(compare_bump_scene, progress=None),
                              write_bump_report))
