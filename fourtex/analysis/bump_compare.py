"""What bump accuracy costs in time: every bump method against the shade-averaging reference.

:func:`fourtex.analysis.measure.compare_scene` times texture filters over texture lookups; bump
shading needs the whole shading pipeline (normal pyramids, tangent frames, the lighting
model), so bump rows are rendered here and measured by the same engine
(:func:`fourtex.analysis.measure.measure_rows`), with the same table, contact sheet and
Pareto plot (:func:`fourtex.analysis.report.write_report`), plus two sweeps in the spirit of
the thesis's figures 177-178:

* rows (:data:`BUMP_ROWS`; a row is a :class:`BumpRow`, and ``register_rows(name, provider,
  suite="bump")`` adds more): ``average``, ``toksvig``, ``sbm k=1, 2, 4, 8, 16, 32`` (quick:
  1, 4, 16), ``sbm auto``, ``sbm auto iso`` (the thesis's isotropic lobes, ``bump_taps = 1``)
  and the ``reference`` (every object with a normal map switched to the row's method);
  ``seconds`` is the median over ``runs`` of the ``bump`` + ``lighting`` stage times of
  the full-size frame (geometry and compositing are shared and not counted);
  ``rmse`` / ``psnr`` / ``max_error`` over the bump-mapped pixels, ``flicker`` over
  ``frames`` frames of the sub-pixel pan. The reference is the converged one
  (:mod:`fourtex.bump.reference`): its RMS per-pixel error estimate is the **noise
  floor** (printed, in ``results.md`` and ``results_meta.json``), and rows whose RMSEs
  differ by less than twice it are marked ``≈`` (docs/ground-truths.md);
* ``error_vs_k.png``: RMSE and seconds of the rows in the ``"k"`` sweep versus k, with
  average and Toksvig as horizontal lines;
* ``error_vs_scale.png``: RMSE and seconds of each row in the ``"scale"`` sweep versus the scale (the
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

from fourtex.analysis.measure import RowRun, check_counts, measure_rows
from fourtex.analysis.metrics import rmse
from fourtex.analysis.report import SuiteReport, Sweep, ranking, sweep_markdown, write_report
from fourtex.analysis.report_files import save_figure, style_sweep_axes, write_json
from fourtex.analysis.rows import ROW_TABLES, RowContext, RowSpec, RowTable, spec_of
from fourtex.analysis.suites import SUITES, Suite
from fourtex.bump.reference import QUICK_MAX_SAMPLES, QUICK_SAMPLE_PIXELS
from fourtex.bump.shading import BumpSampleCapWarning
from fourtex.core.errors import FourtexError
from fourtex.io.atomic import atomic_path
from fourtex.preview.pipeline import pan_shift, render

__all__ = ["K_SWEEP", "SCALES", "QUICK_SCALES", "QUICK_REFERENCE", "BumpRow", "BUMP_ROWS", "BumpComparison",
           "is_bump_scene", "bump_rows", "with_bump", "crop_scene", "compare_bump_scene", "bump_notes",
           "bump_sweeps", "write_bump_report"]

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


#: The truth: the converged shade-averaging reference (``fourtex.bump.reference``).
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


#: The bump suite's rows: :func:`bump_rows` first, then every ``register_rows(..., suite="bump")``.
BUMP_ROWS = ROW_TABLES.register("bump", RowTable("bump", BumpRow))
BUMP_ROWS.register("builtin", lambda ctx: bump_rows(quick=ctx.quick))


@dataclass
class BumpComparison:
    """Rows (reference first) and the two sweeps."""

    rows: list
    k_sweep: list = field(default_factory=list)       # dicts: k, rmse, seconds
    scale_sweep: list = field(default_factory=list)   # dicts: scale, label, rmse, seconds
    crop: int = 0                                     # the crop asked for
    crop_size: tuple = (0, 0)                         # the crop rendered (W, H): at most the scene's size
    messages: list = field(default_factory=list)      # one-line notes the command prints (the reference's cost)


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
        Default: the bump row table (:data:`BUMP_ROWS`: :func:`bump_rows`, ``quick``: k in
        1, 4, 16 only, and every registered provider's rows).
    runs, frames : int
        Timed renders per row (median) and frames of the sub-pixel pan for flicker.
    size : (W, H), optional
        Image size override for the rows (the scale sweep always uses the scene's own
        resolution, on its central ``crop`` x ``crop`` pixels).
    quick : bool
        Fewer rows and scales (QUICK_SCALES), and the reference (hence every row: the
        engine measures every row on the first row's pixels) on a lattice of pixels
        (QUICK_REFERENCE).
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
    if rows is None:
        rows = BUMP_ROWS.rows(RowContext(quick=quick, scene=scene))
    specs = [REFERENCE] + [r for r in rows if spec_of(r).key != spec_of(REFERENCE).key]
    # The reference of a --quick run shades a lattice of pixels (QUICK_REFERENCE); the rows do not.
    ref_scene = _quick_reference(scene) if quick else scene
    shifts = [pan_shift(f, frames, pan) for f in range(frames)]

    def run_row(spec: BumpRow, n: int, bar) -> RowRun:
        times, imgs, masks, refs = _render_row(ref_scene if spec is REFERENCE else scene, spec, n, shifts, bar)
        if spec is not REFERENCE:
            return RowRun(times, imgs, masks)
        if not masks[0].any():
            raise FourtexError("no bump-mapped pixels in view: nothing to compare",
                               str(scene.path) if scene.path else "scene")
        return RowRun(times, imgs, masks, _reference_extra(refs, ref_scene, masks[0]))

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BumpSampleCapWarning)
        out = measure_rows(specs, run_row, runs=runs, frames=frames, truths={"reference": REFERENCE},
                           progress=progress)
        k_sweep = sorted(({"k": int(s.vectors), "rmse": r.rmse, "seconds": r.seconds}
                          for s, r in zip(specs, out, strict=True) if "k" in s.sweeps and isinstance(s.vectors, int)),
                         key=lambda d: d["k"])
        small = crop_scene(full, crop)
        scale_sweep = _scale_sweep(small, [s for s in specs[1:] if "scale" in s.sweeps], scales,
                                   _quick_reference(small, 4) if quick else small) if scales else []
    return BumpComparison(out, k_sweep, scale_sweep, int(crop), tuple(small.camera.size),
                          _cost_messages(out[0].extra))


def _cost_messages(extra: dict) -> list[str]:
    """The reference's cost, one line for the terminal (issue 24)."""
    cost = extra.get("reference_cost")
    if not cost:
        return []
    return [f"reference cost: {cost['cpu_seconds']:.1f} s CPU, {cost['wall_seconds']:.1f} s wall "
            f"({cost['pixels']} pixels: {cost['scope']})"]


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
        a1.set_title(f"error versus scale ({_crop(result)} centre crop)")
        a2.set_title("cost versus scale")
        fig.tight_layout()
        written.append(save_figure(fig, out / "error_vs_scale.png"))
    return written


def _sweep_axes(a_err, a_time, xlabel: str) -> None:
    """Common styling of the error / cost sweep plots (log2 x axis)."""
    style_sweep_axes(a_err, xlabel, "RMSE vs reference (linear)")
    style_sweep_axes(a_time, xlabel, "bump + lighting seconds")


def bump_notes(result: BumpComparison, *, runs: int) -> list[str]:
    """How the bump suite times and measures its rows: the notes of ``results.md``."""
    ref = result.rows[0].extra.get("reference_samples", {})
    return ["- **Timing**: the `bump` and `lighting` stages of the full frame (geometry and compositing are "
            "shared and not counted), median of the timed runs after an untimed warm-up (numba compilation, "
            "normal pyramids, environment levels); the reference is rendered once.",
            "- **Metrics** are in linear light (peak 1 for PSNR) over the bump-mapped pixels only. `reference` "
            "is the converged shade average over the full-resolution normals (`bump = \"reference\"`, "
            f"docs/bump-reference.md), tolerance {ref.get('tolerance', '—')} (linear radiance), "
            f"{ref.get('samples', 0)} samples, {ref.get('capped', 0)} pixel(s) at the sample cap."
            + _cost_note(result.rows[0].extra.get("reference_cost")),
            "- **Flicker**: for each frame of the pan, error = render − that frame's reference; the per-pixel "
            "temporal standard deviation of the error, RMS over the pixels bump-mapped in every frame.",
            f"- **Sweeps**: `bump_sweeps.md` and `bump_sweeps.json`: error versus k (`error_vs_k.png`) and "
            f"versus pattern scale on the central {_crop(result)} pixels (`error_vs_scale.png`)."]


def _cost_note(cost: dict | None) -> str:
    """The reference's cost and scope for the notes ("" when unknown)."""
    if not cost:
        return ""
    return (f" Its cost: {cost['cpu_seconds']:.1f} s CPU, {cost['wall_seconds']:.1f} s wall, on "
            f"{cost['scope']}.")


def _crop(result: BumpComparison) -> str:
    w, h = result.crop_size if result.crop_size[0] else (result.crop, result.crop)
    return f"{w}x{h}"


def bump_sweeps(result: BumpComparison) -> list[Sweep]:
    """The k and scale sweeps as tables, with their plots (``bump_sweeps.md`` and the page)."""
    out = []
    if result.k_sweep:
        out.append(Sweep("SBM error versus k", ["k", "RMSE", "seconds"],
                         [[d["k"], d["rmse"], d["seconds"]] for d in result.k_sweep], figure="error_vs_k.png"))
    if result.scale_sweep:
        labels = list(dict.fromkeys(d["label"] for d in result.scale_sweep if d["label"] != "reference"))
        scales = list(dict.fromkeys(d["scale"] for d in result.scale_sweep))
        rows = []
        for sc in scales:
            row = {d["label"]: d for d in result.scale_sweep if d["scale"] == sc}
            rows.append([sc] + [row[lab]["rmse"] for lab in labels] + [row["reference"]["seconds"]])
        out.append(Sweep(f"RMSE versus scale (central {_crop(result)} pixels)",
                         ["scale"] + labels + ["reference s"], rows, figure="error_vs_scale.png"))
    return out


def write_bump_report(result: BumpComparison, out_dir, *, scene_name: str = "", runs: int = 3,
                      frames: int = 4) -> list[Path]:
    """The compare report (:func:`fourtex.analysis.report.write_report`) plus the sweep plots and tables."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    data = {"k_sweep": result.k_sweep, "scale_sweep": result.scale_sweep, "crop": result.crop,
            "crop_size": list(result.crop_size)}
    written = [write_json(out / "bump_sweeps.json", data)]
    sweeps = bump_sweeps(result)
    lines = [f"# Bump sweeps: {scene_name}", ""]
    for sw in sweeps:
        lines += sweep_markdown(sw)
    p = out / "bump_sweeps.md"
    with atomic_path(p) as tmp:
        tmp.write_text("\n".join(lines), encoding="utf-8")
    written.append(p)
    written += _plots(result, out)
    suite = SuiteReport(title="fourtex compare (bump)", measured="bump-mapped pixels", pixels="bump-mapped pixels",
                        notes=bump_notes(result, runs=runs), sweeps=sweeps,
                        conclusion=ranking(result.rows, [r for r in result.rows if "truth" not in r.extra]),
                        time="bump + lighting stage time of the frame, s (median)")
    return written + write_report(result.rows, out, scene_name=scene_name, runs=runs, frames=frames, suite=suite)


SUITES.register("bump", Suite("bump", 10, is_bump_scene, functools.partial(compare_bump_scene, progress=None),
                              write_bump_report, rows=BUMP_ROWS))
