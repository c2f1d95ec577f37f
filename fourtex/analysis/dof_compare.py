"""What see-through accuracy costs in time: every depth-of-field method against thin-lens ray tracing.

The rows (docs/dof.md "Measurements"): ``pinhole`` (no lens: what the frame looks
like without depth of field), ``gather`` (the single-layer baseline), ``layered`` with
1, 2, 4 and 8 A-buffer layers (plus ``layered 4 thesis``: the thesis's accumulation
order, outside ``quick``) and the ``reference`` (thin-lens ray tracing with the
scene's ``dof_samples``), all measured against the reference:

* ``seconds``: median over ``runs`` of the whole render of the frame -- geometry,
  shading and depth of field (the reference is rendered once); the depth-of-field
  stage alone is ``extra["dof_seconds"]``;
* ``rmse`` / ``psnr`` / ``max_error`` over the whole frame, and the same over the
  **see-through mask** (:func:`fourtex.preview.dof.layers.see_through_mask`, computed
  from the 8-layer A-buffer of frame 0: pixels whose out-of-focus foreground partly
  covers what lies behind it) in ``extra``;
* ``flicker`` over ``frames`` frames of the sub-pixel pan (each frame against its own
  reference, so the reference's noise is part of it);
* ``error_vs_layers.png``: frame and mask RMSE of layered against the layers, gather as
  lines; ``error_vs_aperture.png``: frame and mask RMSE of gather and layered 4 against
  the aperture (the scene's times :data:`APERTURE_SCALES`), rendered at most
  :data:`SWEEP_SIZE` pixels on the long side.

Rows are :class:`DofRow` in :data:`DOF_ROWS`; ``register_rows(name, provider, suite="dof")``
adds more, and a row joins the layers or aperture sweep by naming it in ``sweeps``.
Every row is measured by the shared engine (:func:`fourtex.analysis.measure.measure_rows`).

Files: the compare report (:func:`fourtex.analysis.report.write_report`: JSON,
contact sheet, heat maps, Pareto plot) with a depth-of-field ``results.md``, plus
``dof_sweeps.json``, ``see_through_mask.png`` and the two plots.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fourtex.analysis.measure import RowRun, check_counts, measure_rows
from fourtex.analysis.metrics import max_error, psnr, rmse
from fourtex.analysis.plots import save_png
from fourtex.analysis.report import Column, SuiteReport, Sweep, image_notes, ranking, tie_marks, write_report
from fourtex.analysis.report_files import save_figure, style_sweep_axes, write_json
from fourtex.analysis.results import TIE_FLOORS, fmt
from fourtex.analysis.rows import ROW_TABLES, RowContext, RowSpec, RowTable, spec_of
from fourtex.analysis.suites import SUITES, Suite
from fourtex.core.errors import FourtexError
from fourtex.preview.dof.layers import see_through_mask
from fourtex.preview.pipeline import pan_shift, render
from fourtex.preview.stages.dof import dof_settings

__all__ = ["LAYER_SWEEP", "APERTURE_SCALES", "QUICK_APERTURE_SCALES", "SWEEP_SIZE", "QUICK_SAMPLES", "DofRow",
           "DOF_ROWS", "DofComparison", "is_dof_scene", "with_dof", "dof_rows", "compare_dof_scene", "headline",
           "dof_notes", "dof_sweeps", "conclusion", "dof_markdown",
           "write_dof_report"]

#: A-buffer layers swept.
LAYER_SWEEP = (1, 2, 4, 8)
#: Aperture multiples swept (error versus aperture).
APERTURE_SCALES = (0.25, 0.5, 1.0, 2.0)
QUICK_APERTURE_SCALES = (0.5, 1.0, 2.0)
#: Longest side of the aperture sweep's renders (quick: half).
SWEEP_SIZE = 96
#: Reference lens samples in ``quick`` runs (at most).
QUICK_SAMPLES = 64
#: The layers of the A-buffer the see-through mask is taken from.
MASK_LAYERS = 8


@dataclass(frozen=True)
class DofRow:
    """One row: a label, the method and its keys (``layers``, ``order``)."""

    label: str
    method: str
    layers: int | None = None
    order: str | None = None
    sweeps: tuple = ()

    def keys(self) -> dict:
        """The camera keys this row sets (``aperture = 0`` for the pinhole)."""
        if self.method == "pinhole":
            return {"aperture": 0.0}
        k = {"dof": self.method}
        if self.layers is not None:
            k["dof_layers"] = self.layers
        if self.order is not None:
            k["dof_order"] = self.order
        return k

    def spec(self) -> RowSpec:
        opts = {k: v for k, v in self.keys().items() if k != "dof"}
        return RowSpec(self.label, f"dof-{self.method}", opts, "float64", self.sweeps)


#: The truth: thin-lens ray tracing with the scene's ``dof_samples``.
REFERENCE = DofRow("reference", "reference", sweeps=("reference",))
#: The A-buffer layers of the row the aperture sweep follows beside gather.
APERTURE_LAYERS = 4


def dof_rows(*, quick: bool = False) -> list[DofRow]:
    """The standard rows without the reference: pinhole, gather, layered 1/2/4/8 (and 4 in the thesis's order).

    ``gather`` and ``layered 4`` are also in the ``"aperture"`` sweep (error versus
    aperture); gather, the first row of that sweep, is the baseline the others are
    compared with.
    """
    rows = [DofRow("pinhole", "pinhole", sweeps=("baseline",)),
            DofRow("gather", "gather", sweeps=("baseline", "aperture"))]
    rows += [DofRow(f"layered {k}", "layered", k,
                    sweeps=("layers",) + (("aperture",) if k == APERTURE_LAYERS else ())) for k in LAYER_SWEEP]
    if not quick:
        rows.append(DofRow("layered 4 thesis", "layered", 4, "thesis", sweeps=("order",)))
    return rows


#: The depth-of-field suite's rows: :func:`dof_rows` first, then every ``register_rows(..., suite="dof")``.
DOF_ROWS = ROW_TABLES.register("dof", RowTable("dof", DofRow))
DOF_ROWS.register("builtin", lambda ctx: dof_rows(quick=ctx.quick))


@dataclass
class DofComparison:
    """Rows (reference first), the see-through mask and the sweeps."""

    rows: list
    mask: np.ndarray
    layer_sweep: list = field(default_factory=list)      # dicts: layers, rmse, rmse_mask, seconds
    aperture_sweep: list = field(default_factory=list)   # dicts: scale, aperture, label, rmse, rmse_mask, ...
    reference: dict = field(default_factory=dict)        # convergence of frame 0's reference


def is_dof_scene(scene) -> bool:
    """Whether the camera has a lens (``aperture > 0``): the `fourtex compare` switch."""
    return float(scene.camera.extra.get("aperture", 0.0)) > 0.0


def with_dof(scene, **keys):
    """The scene with camera keys replaced (e.g. ``dof="gather"``, ``aperture=0.0``)."""
    cam = dataclasses.replace(scene.camera, extra={**scene.camera.extra, **keys})
    return dataclasses.replace(scene, camera=cam)


def _dof_seconds(result) -> float:
    return float(sum(s for n, s in result.stats.stages if n == "dof"))


def _render(scene, shift=(0.0, 0.0)):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return render(scene, shift=shift, progress=False)


def _run_row(scene, row: DofRow, runs: int, shifts, bar):
    """Warm up, time ``runs`` renders of frame 0, render the other pan frames."""
    sc = with_dof(scene, **row.keys())
    _render(sc.with_size((8, 8)))  # numba compilation, in-memory pre-processing
    times, dof_times, r0 = [], [], None
    for _ in range(runs):
        t0 = time.perf_counter()
        r0 = _render(sc, shifts[0])
        times.append(time.perf_counter() - t0)
        dof_times.append(_dof_seconds(r0))
        if bar is not None:
            bar.update(1)
    imgs = [r0.image]
    for sh in shifts[1:]:
        imgs.append(_render(sc, sh).image)
        if bar is not None:
            bar.update(1)
    return times, dof_times, np.stack(imgs), r0


def _mask_metrics(img, ref, mask) -> dict:
    """RMSE, PSNR and max error over the mask; None where undefined (empty mask, PSNR of a perfect match)."""
    if not mask.any():
        return {"rmse_mask": None, "psnr_mask": None, "max_error_mask": None}
    p = psnr(img, ref, mask=mask)
    return {"rmse_mask": rmse(img, ref, mask=mask), "psnr_mask": p if math.isfinite(p) else None,
            "max_error_mask": max_error(img, ref, mask=mask)}


def _see_through(scene, shift) -> np.ndarray:
    r = _render(with_dof(scene, dof="layered", dof_layers=MASK_LAYERS), shift)
    return see_through_mask(r.data["dof"]["abuffer"])


def compare_dof_scene(scene, *, rows=None, runs: int = 3, frames: int = 4, size=None, quick: bool = False,
                      apertures=None, sweep_size: int | None = None, pan=(1.0, 1.0),
                      progress: bool | None = False) -> DofComparison:
    """Measure every depth-of-field row against the thin-lens reference (module docstring).

    Parameters
    ----------
    scene : Scene
        The camera must have an ``aperture > 0`` (and a ``focus_distance``).
    rows : list of DofRow, optional
        Default: the depth-of-field row table (:data:`DOF_ROWS`: :func:`dof_rows` and every
        registered provider's rows).
    runs, frames : int
        Timed renders per row (median) and frames of the sub-pixel pan.
    size : (W, H), optional
        Image size override.
    quick : bool
        Fewer rows and apertures, reference samples capped at :data:`QUICK_SAMPLES`,
        the aperture sweep at half :data:`SWEEP_SIZE`.
    apertures : sequence of float, optional
        Aperture multiples swept (``()`` skips the sweep).
    sweep_size : int, optional
        Longest side of the sweep's renders.

    Raises
    ------
    FourtexError
        The camera has no lens.
    """
    runs, frames = check_counts(runs, frames)
    if not is_dof_scene(scene):
        raise FourtexError("the camera has no aperture: nothing to compare",
                           str(scene.path) if scene.path else "scene")
    dof_settings(scene)  # a missing focus_distance is a scene error before any work
    if size is not None:
        scene = scene.with_size(size)
    if quick:
        n = min(QUICK_SAMPLES, int(scene.camera.extra.get("dof_samples", QUICK_SAMPLES)))
        scene = with_dof(scene, dof_samples=n)
    if rows is None:
        rows = DOF_ROWS.rows(RowContext(quick=quick, scene=scene))
    specs = [REFERENCE] + [r for r in rows if spec_of(r).key != spec_of(REFERENCE).key]
    shifts = [pan_shift(f, frames, pan) for f in range(frames)]
    apertures = (QUICK_APERTURE_SCALES if quick else APERTURE_SCALES) if apertures is None else tuple(apertures)
    sweep_size = int(sweep_size or (SWEEP_SIZE // 2 if quick else SWEEP_SIZE))

    def run_row(spec: DofRow, n: int, bar) -> RowRun:
        times, dof_times, imgs, r0 = _run_row(scene, spec, n, shifts, bar)
        extra = {"dof_seconds": float(np.median(dof_times))}
        info = r0.data.get("dof", {})
        if "abuffer" in info:
            extra["abuffer"] = info["abuffer"].stats
        if spec is REFERENCE:
            conv = info["convergence"].to_json()
            # The half-sample estimate's RMS distance estimates the reference's own RMS error:
            # its noise floor, so rows closer than twice it are tied (docs/ground-truths.md).
            extra.update(convergence=conv, truth="reference", noise_floor=conv["rms_error"],
                         max_error_estimate=conv["max_error"], unconverged=0)
        return RowRun(times, imgs, None, extra)

    full = np.ones(scene.camera.size[::-1], dtype=bool)
    mask = _see_through(scene, shifts[0])
    out = measure_rows(specs, run_row, runs=runs, frames=frames, truths={"reference": REFERENCE}, mask=full,
                       progress=progress)
    ref = out[0]
    for r in out:
        e = r.extra
        r.extra = {"dof_seconds": e["dof_seconds"], **_mask_metrics(r.image, ref.image, mask),
                   "mask_pixels": int(mask.sum()), **{k: v for k, v in e.items() if k != "dof_seconds"}}
    layer_sweep = sorted(({"layers": s.layers, "rmse": r.rmse, "rmse_mask": r.extra["rmse_mask"], "seconds": r.seconds}
                          for s, r in zip(specs, out, strict=True) if "layers" in s.sweeps and s.method == "layered"),
                         key=lambda d: d["layers"])
    swept = [s for s in specs if "aperture" in s.sweeps]
    ap = _aperture_sweep(scene, swept, apertures, sweep_size) if apertures and swept else []
    return DofComparison(out, mask, layer_sweep, ap, ref.extra["convergence"])


def _aperture_sweep(scene, swept: list, scales, sweep_size: int) -> list[dict]:
    """RMSE (frame and see-through mask) and seconds of the ``swept`` rows at each aperture multiple."""
    W, H = scene.camera.size
    f = min(1.0, sweep_size / max(W, H))
    small = scene.with_size((max(1, round(W * f)), max(1, round(H * f))))
    a0 = float(scene.camera.extra["aperture"])
    out = []
    for s in scales:
        sc = with_dof(small, aperture=a0 * float(s))
        ref = _render(with_dof(sc, dof="reference")).image
        lay = _render(with_dof(sc, dof="layered", dof_layers=MASK_LAYERS))
        mask = see_through_mask(lay.data["dof"]["abuffer"])
        for row in swept:
            label = row.label
            t0 = time.perf_counter()
            img = _render(with_dof(sc, **row.keys())).image
            sec = time.perf_counter() - t0
            out.append({"scale": float(s), "aperture": a0 * float(s), "label": label, "rmse": rmse(img, ref),
                        "rmse_mask": _mask_metrics(img, ref, mask)["rmse_mask"], "mask_pixels": int(mask.sum()),
                        "seconds": sec})
    return out


# --------------------------------------------------------------------------- report


def _aperture_labels(result: DofComparison) -> list[str]:
    """The rows of the aperture sweep, its baseline (gather) first."""
    return list(dict.fromkeys(d["label"] for d in result.aperture_sweep)) or [
        r.label for r in result.rows if "aperture" in r.spec.sweeps]


def headline(result: DofComparison) -> list[str]:
    """``results.md``'s summary: each row of the aperture sweep against its first (gather), at the scene's aperture."""
    by = {r.label: r for r in result.rows}
    labels = [lab for lab in _aperture_labels(result) if lab in by]
    ref = result.rows[0]
    out = []
    for lab in labels[1:]:
        g, row = by[labels[0]], by[lab]
        gm, lm = g.extra.get("rmse_mask"), row.extra.get("rmse_mask")
        ratio = gm / lm if gm is not None and lm else math.nan
        speed = ref.seconds / row.seconds if row.seconds > 0 else math.nan
        out += ["", f"{lab[0].upper() + lab[1:]} against {labels[0]}: see-through RMSE {fmt(ratio, 3)}x lower, "
                    f"{fmt(speed, 3)}x faster than the reference."]
    return out


def dof_notes() -> list[str]:
    """How the depth-of-field suite times and measures its rows: the notes of ``results.md`` and the page."""
    return ["- **Timing**: the whole render of the frame (geometry, texture filtering, shading, depth of field), "
            "median of the timed runs after an untimed warm-up (numba compilation, in-memory pre-processing); "
            "`dof s` is the depth-of-field stage alone. The pinhole row is the same frame without a lens.",
            "- **Metrics** in linear light (PSNR peak 1) over every pixel, and over the **see-through mask**: "
            "pixels whose nearest surface is an out-of-focus foreground (in front of the plane of focus, circle "
            "of confusion >= 2 px) with another surface behind it, within half a circle of confusion of its "
            "silhouette (`see_through_mask.png`). There the lens sees past the foreground; one layer cannot.",
            "- **Reference**: thin-lens ray tracing, stratified concentric-disk lens samples, each ray with its own "
            "texture footprint; its own RMS error is estimated from the half-sample estimate: that is the noise "
            f"floor, and rows whose frame RMSEs differ by less than {TIE_FLOORS:g}x it are marked ≈.",
            "- **Flicker**: per-pixel temporal standard deviation of (render − that frame's reference) over the "
            "pan, RMS over the frame (includes the reference's own noise).",
            "- docs/dof.md describes the methods, the mask and the culling."]


def dof_sweeps(result: DofComparison) -> list[Sweep]:
    """The layers and aperture sweeps as tables (with their plots) for the page."""
    out = []
    if result.layer_sweep:
        out.append(Sweep("Error versus layers", ["layers", "RMSE", "RMSE mask", "seconds"],
                         [[d["layers"], d["rmse"], d["rmse_mask"], d["seconds"]] for d in result.layer_sweep],
                         figure="error_vs_layers.png"))
    if result.aperture_sweep:
        out.append(Sweep("Error versus aperture", ["aperture", "row", "RMSE", "RMSE mask", "mask pixels"],
                         [[d["aperture"], d["label"], d["rmse"], d["rmse_mask"], d["mask_pixels"]]
                          for d in result.aperture_sweep], figure="error_vs_aperture.png"))
    return out


def conclusion(result: DofComparison) -> str:
    """The ranking of every row under the reference (ties marked), then each aperture-sweep row against gather."""
    line = ranking(result.rows, [r for r in result.rows if "truth" not in r.extra])
    return " ".join([line] + [x for x in headline(result) if x])


def dof_markdown(result: DofComparison, *, scene_name: str = "", runs: int = 3, frames: int = 4) -> str:
    """``results.md``: every row with frame and see-through metrics, the sweeps and the notes."""
    rows = result.rows
    ref = rows[0]
    H, W = ref.image.shape[:2]
    conv = result.reference
    marks = tie_marks(rows)
    lines = [f"# fourtex compare (depth of field): {scene_name}", "",
             f"{W}x{H} pixels, {int(result.mask.sum())} in the see-through mask, {runs} timed run(s) per row "
             f"(reference: 1), flicker over {frames} frame(s) of a sub-pixel pan. Reference: "
             f"{conv.get('samples')} lens rays per pixel, estimated RMS error {fmt(conv.get('rms_error'), 3)} "
             f"(full versus half estimate).", ""]
    line = ranking(rows, [r for r in rows if "truth" not in r.extra])
    if line:
        lines += [line, ""]
    lines += ["| # | row | seconds | dof s | ×ref time | RMSE | PSNR dB | max error | RMSE mask | PSNR mask | flicker "
              "| ≈ (tied within the noise floor) |",
              "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for i, r in enumerate(rows):
        rel = r.seconds / ref.seconds if ref.seconds > 0 else math.nan
        e = r.extra
        lines.append(f"| {i} | {r.label} | {r.seconds:.4g} | {e.get('dof_seconds', 0.0):.4g} | {rel:.3g} | "
                     f"{fmt(r.rmse)} | {fmt(r.psnr, 4)} | {fmt(r.max_error)} | {fmt(e.get('rmse_mask'))} | "
                     f"{fmt(e.get('psnr_mask'), 4)} | {fmt(r.flicker)} | {marks[i]} |")
    lines += ["", "## Error versus layers", "", "| layers | RMSE | RMSE mask | seconds |", "|---:|---:|---:|---:|"]
    lines += [f"| {d['layers']} | {fmt(d['rmse'])} | {fmt(d['rmse_mask'])} | {d['seconds']:.4g} |"
              for d in result.layer_sweep]
    if result.aperture_sweep:
        lines += ["", "## Error versus aperture", "", "| aperture | row | RMSE | RMSE mask | mask pixels |",
                  "|---:|---|---:|---:|---:|"]
        lines += [f"| {d['aperture']:.4g} | {d['label']} | {fmt(d['rmse'])} | {fmt(d['rmse_mask'])} | "
                  f"{d['mask_pixels']} |" for d in result.aperture_sweep]
    lines += headline(result)
    lines += ["", "## Notes", ""] + dof_notes() + image_notes(rows)
    return "\n".join(lines) + "\n"


def _nan(x) -> float:
    return math.nan if x is None else x


def _plots(result: DofComparison, out: Path) -> list[Path]:
    import matplotlib  # deferred: matplotlib costs 0.5 s to import and only plots need it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    # The single-layer baseline drawn as lines beside the layered rows.
    base = next((r for r in result.rows if r.spec.filter_name == "dof-gather"), None)
    if result.layer_sweep:
        fig, ax = plt.subplots(figsize=(6, 4.2), dpi=110)
        ks = [d["layers"] for d in result.layer_sweep]
        ax.plot(ks, [d["rmse"] for d in result.layer_sweep], "o-", color="tab:orange", label="layered, frame")
        ax.plot(ks, [_nan(d["rmse_mask"]) for d in result.layer_sweep], "s-", color="tab:red", label="layered, mask")
        if base is not None:
            ax.axhline(base.rmse, color="tab:blue", ls="--", label=f"{base.label}, frame")
            if base.extra.get("rmse_mask") is not None:
                ax.axhline(base.extra["rmse_mask"], color="tab:purple", ls=":", label=f"{base.label}, mask")
        style_sweep_axes(ax, "A-buffer layers", "RMSE vs reference (linear)")
        ax.set_title("error versus layers")
        fig.tight_layout()
        written.append(save_figure(fig, out / "error_vs_layers.png"))
    if result.aperture_sweep:
        fig, ax = plt.subplots(figsize=(6, 4.2), dpi=110)
        colours = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")
        for i, lab in enumerate(_aperture_labels(result)):
            c = colours[i % len(colours)]
            pts = [d for d in result.aperture_sweep if d["label"] == lab]
            xs = [d["aperture"] for d in pts]
            ax.plot(xs, [d["rmse"] for d in pts], "o-", color=c, label=f"{lab}, frame")
            ax.plot(xs, [_nan(d["rmse_mask"]) for d in pts], "s--", color=c, label=f"{lab}, mask")
        style_sweep_axes(ax, "aperture (scene units)", "RMSE vs reference (linear)")
        ax.set_title("error versus aperture")
        fig.tight_layout()
        written.append(save_figure(fig, out / "error_vs_aperture.png"))
    return written


#: The page's own columns for the depth-of-field rows.
DOF_COLUMNS = [Column("dof s", lambda r: r.extra.get("dof_seconds"), 4),
               Column("RMSE mask", lambda r: r.extra.get("rmse_mask")),
               Column("PSNR mask", lambda r: r.extra.get("psnr_mask"), 4),
               Column("max mask", lambda r: r.extra.get("max_error_mask"))]


def write_dof_report(result: DofComparison, out_dir, *, scene_name: str = "", runs: int = 3,
                     frames: int = 4) -> list[Path]:
    """The compare report with a depth-of-field ``results.md``, the sweeps, the mask and the plots."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    data = {"layer_sweep": result.layer_sweep, "aperture_sweep": result.aperture_sweep,
            "mask_pixels": int(result.mask.sum()), "reference": result.reference}
    written = [write_json(out / "dof_sweeps.json", data)]
    p = out / "see_through_mask.png"
    m = np.where(result.mask, 255, 0).astype(np.uint8)
    save_png(p, np.repeat(m[:, :, None], 3, axis=2))
    written.append(p)
    written += _plots(result, out)
    suite = SuiteReport(title="fourtex compare (depth of field)", measured="pixels", pixels="pixels",
                        notes=dof_notes(), conclusion=conclusion(result), sweeps=dof_sweeps(result),
                        markdown=dof_markdown(result, scene_name=scene_name, runs=runs, frames=frames),
                        columns=DOF_COLUMNS, time="whole render of the frame, s (median)",
                        figures=[("see_through_mask.png", f"see-through mask ({int(result.mask.sum())} pixels, "
                                                          "white): where the metrics `... mask` are taken")])
    return written + write_report(result.rows, out, scene_name=scene_name, runs=runs, frames=frames, suite=suite)


SUITES.register("dof", Suite("dof", 20, is_dof_scene, functools.partial(compare_dof_scene, progress=None),
                             write_dof_report, rows=DOF_ROWS))
