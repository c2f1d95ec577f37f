"""The compare report every suite writes: results.json/.md, results_meta.json, contact sheet, heat maps, Pareto plot.

:func:`write_report` writes the measured rows of any suite; what differs between
suites (the notes on how rows are timed and measured, the sweeps, the conclusion, a
suite's own ``results.md``) comes in a :class:`SuiteReport`. Every file goes to a
temporary name and is renamed into place (``fourtex.io.atomic``).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from itertools import pairwise
from pathlib import Path

from fourtex.analysis.machine import machine_info
from fourtex.analysis.plots import HEAT_SCALE, contact_sheet, heat_panels, pareto_plot, save_png, to_srgb8
from fourtex.analysis.report_page import write_page
from fourtex.analysis.results import SHORT, TIE_FLOORS, Row, fmt, noise_floors, tie_order, ties, truth_names
from fourtex.io.atomic import atomic_path

__all__ = ["Sweep", "Column", "SuiteReport", "SHORT", "heat_filename", "frame_filename", "ranking", "sweep_markdown",
           "image_notes", "report_notes", "markdown", "tie_marks", "text_table", "write_report"]



@dataclass
class Sweep:
    """One sweep of a suite, for ``results.md`` and the page: a table, its plot and a one-line summary.

    Attributes
    ----------
    title : str
    columns : list of str
    rows : list of list
        Cells: numbers (shown with 4 significant digits, sorted numerically on the page)
        or strings.
    figure : str, optional
        File name of the sweep's plot in the output folder.
    summary : str
        A markdown line under the table (e.g. which value has the lowest error).
    """

    title: str
    columns: list
    rows: list
    figure: str | None = None
    summary: str = ""


@dataclass(frozen=True)
class Column:
    """A suite's own column of the page's rows table: ``value(row) -> number, str or None``."""

    title: str
    value: Callable
    digits: int = 5


@dataclass
class SuiteReport:
    """What a suite adds to the shared report.

    Attributes
    ----------
    title : str
        Heading of ``results.md`` and the page (followed by ``": scene name"``).
    measured : str
        What is measured per frame, for the first line (``"textured lookups"``).
    pixels : str
        The pixels the metrics and noise floors cover (``"textured pixels"``).
    notes : list of str
        Markdown lines of the notes section, after the truths' noise floors: how this
        suite times and measures its rows.
    conclusion : str
        One markdown line under the summary (e.g. :func:`ranking`).
    sweeps : list of Sweep
        The suite's sweeps: a ``## Sweeps`` section of ``results.md`` and of the page.
    markdown : str, optional
        The suite's own ``results.md``, replacing the shared one.
    columns : list of Column
        Further columns of the page's rows table (e.g. the see-through mask's RMSE).
    figures : list of (file name, caption)
        Further images of the page (e.g. the see-through mask).
    time : str
        What ``seconds`` measures, for the Pareto plot's axis.
    """

    title: str = "fourtex compare"
    measured: str = "measured pixels"
    pixels: str = "measured pixels"
    notes: list = field(default_factory=list)
    conclusion: str = ""
    sweeps: list = field(default_factory=list)
    markdown: str | None = None
    columns: list = field(default_factory=list)
    figures: list = field(default_factory=list)
    time: str = "filtering time over the scene's lookups, s (median)"


def _slug(i: int, label: str) -> str:
    return f"{i:02d}_" + re.sub(r"[^A-Za-z0-9.=-]+", "_", label).strip("_").replace("=", "")


def heat_filename(i: int, row: Row) -> str:
    """File name of row ``i``'s error heat map."""
    return f"error_{_slug(i, row.label)}.png"


def frame_filename(i: int, row: Row) -> str:
    """File name of row ``i``'s frame (sRGB, full resolution)."""
    return f"frame_{_slug(i, row.label)}.png"


def ranking(rows: list[Row], key: list[Row]) -> str:
    """One line: the RMSE ranking of the ``key`` rows under each truth, and which orders hold under every truth.

    Two rows closer than ``TIE_FLOORS`` noise floors of a truth are tied under it (``≈``).
    With one truth, only its ranking.
    """
    names = truth_names(rows)
    if not names or not key:
        return ""
    floors = noise_floors(rows)

    def order(a, b, t):
        return tie_order(a, b, t, floors.get(t, 0.0))

    ranks = []
    for t in names:
        srt = sorted(key, key=lambda r: r.metric("rmse", t))
        txt = srt[0].label + f" {srt[0].metric('rmse', t):.3g}"
        for a, b in pairwise(srt):
            txt += f" {'≈' if order(a, b, t) == '≈' else '<'} {b.label} {b.metric('rmse', t):.3g}"
        ranks.append(f"{t}: {txt}")
    if len(names) == 1:
        return f"**Conclusions** (RMSE, ≈ within {TIE_FLOORS:g}x the noise floor) — " + ranks[0] + "."
    differ = []
    for i, a in enumerate(key):
        for b in key[i + 1:]:
            o = [order(a, b, t) for t in names]
            if len(set(o)) > 1:
                orders = ", ".join(f"{t} {x}" for t, x in zip(names, o, strict=True))
                differ.append(f"{a.label} vs {b.label} ({orders})")
    tail = ("every pairwise order holds under both truths" if not differ else
            "orders that hold under only one truth or tie under one: " + "; ".join(differ))
    return "**Conclusions** (RMSE, key rows) — " + "; ".join(ranks) + ". " + tail[0].upper() + tail[1:] + "."


def sweep_markdown(sweep: Sweep) -> list[str]:
    """A sweep as markdown: its title, table and summary."""
    def cell(v):
        return fmt(v, 4) if isinstance(v, float) else str(v)

    lines = [f"### {sweep.title}", "", "| " + " | ".join(sweep.columns) + " |",
             "|" + "|".join("---:" if any(isinstance(r[j], (int, float)) for r in sweep.rows) else "---"
                            for j in range(len(sweep.columns))) + "|"]
    lines += ["| " + " | ".join(cell(v) for v in r) + " |" for r in sweep.rows]
    if sweep.figure:
        lines += ["", f"Plot: `{sweep.figure}`."]
    if sweep.summary:
        lines += ["", sweep.summary]
    return lines + [""]


def _truths_notes(rows: list[Row], pixels: str) -> list[str]:
    floors = noise_floors(rows)
    out = []
    for t in truth_names(rows):
        truth_row = next((r for r in rows if r.extra.get("truth") == t), None)
        if truth_row is None:
            continue
        fl = floors.get(t, math.nan)
        top = fmt(truth_row.extra.get("max_error_estimate"), 3)
        out.append(f"- **Noise floor ({t})**: {fmt(fl, 3)} RMS (max {top}) "
                   f"— the `{truth_row.label}` row's own per-pixel error estimate over the {pixels}, "
                   f"{truth_row.extra.get('unconverged', 0)} pixel(s) unconverged. Rows whose RMSEs differ by "
                   f"less than {TIE_FLOORS:g}x the floor are marked ≈: their order under this truth is not "
                   "measured (docs/ground-truths.md).")
    return out


def image_notes(rows: list[Row]) -> list[str]:
    """The notes on the report's images: heat maps, frames, contact sheet, Pareto plot, the page."""
    names = truth_names(rows)
    return [f"- **Heat maps** (`error_NN_*.png`): max over channels of |render − reference| per pixel, "
            f"linear light, colour map *inferno* on the fixed scale 0 (black) to {HEAT_SCALE} (yellow), drawn "
            "under the panels; larger errors saturate. Background pixels are 0."
            + (" One panel per truth, left to right: " + ", ".join(names) + "." if len(names) > 1 else ""),
            "- **Frames** (`frame_NN_*.png`): each row's frame, sRGB, full resolution.",
            "- **Contact sheet**: each row's frame, sRGB; the label shows the row and its RMSE.",
            "- **Pareto plot**: RMSE versus seconds, log axes"
            + (", one panel per truth" if len(names) > 1 else "")
            + "; the references are the dashed vertical lines; every row is labelled, no label over another "
              "(far ones have a leader line).",
            "- **report.html**: all of this on one page (sortable table, images with a zoom); open it in a browser."]


def report_notes(rows: list[Row], suite: SuiteReport) -> list[str]:
    """The notes of ``results.md`` and the page: the truths' noise floors, the suite's notes, the images."""
    return _truths_notes(rows, suite.pixels) + list(suite.notes) + image_notes(rows)


def markdown(rows: list[Row], *, scene_name: str = "", runs: int = 3, frames: int = 4,
             reference_runs: int | None = 1, suite: SuiteReport | None = None) -> str:
    """``results.md``: every row against every truth, the truths' noise floors, the suite's notes and sweeps."""
    suite = suite or SuiteReport()
    ref = rows[0]
    H, W = ref.image.shape[:2]
    names = truth_names(rows)
    extra_truths = names[1:]
    floors = noise_floors(rows)
    tied = {t: ties(rows, t, floors.get(t, math.nan)) for t in names}
    head = "| # | row | filter | params | seconds | ×ref time | RMSE | PSNR dB | max error | flicker |"
    rule = "|---:|---|---|---|---:|---:|---:|---:|---:|---:|"
    for t in extra_truths:
        sh = SHORT.get(t, t)
        head += f" RMSE {sh} | PSNR {sh} | max {sh} | flicker {sh} |"
        rule += "---:|---:|---:|---:|"
    if floors:
        head += " ≈ (tied within the noise floor) |"
        rule += "---|"
    lines = [f"# {suite.title}: {scene_name}", "",
             f"{W}x{H} pixels, {ref.pixels} {suite.measured} per frame, {runs} timed run(s) per row "
             f"(reference: {reference_runs or runs}), flicker over {frames} frame(s) of a sub-pixel pan.", ""]
    if len(names) > 1:
        lines += [f"Every row is measured against {len(names)} ground truths (docs/ground-truths.md): "
                  f"plain columns against **{names[0]}** (`reference`), "
                  + ", ".join(f"*{SHORT.get(t, t)}* columns against **{t}**" for t in extra_truths) + ".", ""]
    if suite.conclusion:
        lines += [suite.conclusion, ""]
    lines += [head, rule]
    for i, r in enumerate(rows):
        params = ", ".join(f"{k}={v}" for k, v in r.spec.params().items())
        rel = r.seconds / ref.seconds if ref.seconds > 0 else math.nan
        cells = (f"| {i} | {r.label} | {r.spec.filter_name} | {params} | {r.seconds:.4g} | {rel:.3g} | "
                 f"{fmt(r.rmse)} | {fmt(r.psnr, 4)} | {fmt(r.max_error)} | {fmt(r.flicker)} |")
        for t in extra_truths:
            cells += (f" {fmt(r.metric('rmse', t))} | {fmt(r.metric('psnr', t), 4)} | "
                      f"{fmt(r.metric('max_error', t))} | {fmt(r.metric('flicker', t))} |")
        if floors:
            marks = [f"{SHORT.get(t, t)}: {','.join(map(str, tied[t][i]))}" for t in names if i in tied[t]]
            cells += f" {'; '.join(marks)} |"
        lines.append(cells)
    lines += ["", "## Notes", ""] + report_notes(rows, suite)
    if suite.sweeps:
        lines += ["", "## Sweeps", ""]
        for sw in suite.sweeps:
            lines += sweep_markdown(sw)
    lines.append("")
    return "\n".join(lines)


def tie_marks(rows: list[Row]) -> list[str]:
    """Per row, the rows it ties with under each truth (``"bil: 3,4; bl: 5"``; empty when none)."""
    names = truth_names(rows)
    floors = noise_floors(rows)
    tied = {t: ties(rows, t, floors.get(t, math.nan)) for t in names}
    return ["; ".join(f"{SHORT.get(t, t)}: {','.join(map(str, tied[t][i]))}" for t in names if i in tied[t])
            for i in range(len(rows))]


def text_table(rows: list[Row]) -> list[str]:
    """The rows as the lines ``fourtex compare`` prints: time and error against each truth, ties marked ``≈``."""
    truths = truth_names(rows)[1:]
    marks = tie_marks(rows)
    head = (f"{'#':>2s} {'row':<28s} {'seconds':>9s} {'RMSE':>9s} {'PSNR':>7s} {'flicker':>9s}"
            + "".join(f" {'RMSE ' + SHORT.get(t, t):>10s}" for t in truths))
    out = [head + (" ≈ (tied within the noise floor)" if noise_floors(rows) else "")]
    for i, r in enumerate(rows):
        ps = "inf" if r.psnr == float("inf") else f"{r.psnr:.2f}"
        line = (f"{i:2d} {r.label:<28s} {r.seconds:9.4f} {r.rmse:9.5f} {ps:>7s} {r.flicker:9.5f}"
                + "".join(f" {r.metric('rmse', t):10.5f}" for t in truths))
        out.append(line + (f" ≈ {marks[i]}" if marks[i] else ""))
    for r in rows:
        extra = r.extra or {}
        if "noise_floor" in extra:
            out.append(f"noise floor ({extra['truth']}): {extra['noise_floor']:.3g} RMS, "
                       f"{extra.get('unconverged', 0)} unconverged pixel(s)")
    return out


def write_report(rows: list[Row], out_dir, *, scene_name: str = "", runs: int = 3, frames: int = 4,
                 reference_runs: int | None = 1, suite: SuiteReport | None = None) -> list[Path]:
    """Write the report of measured ``rows`` (the truths first) into ``out_dir``.

    Files: ``results.json`` (one object per row, with its ``heat_map`` and ``frame``
    file names), ``results_meta.json`` (scene, counts, truths, noise floors, machine),
    ``results.md``, ``contact_sheet.png``, one heat map ``error_NN_*.png`` (one panel per
    truth, with the colour scale) and one frame ``frame_NN_*.png`` (sRGB, full
    resolution) per row, ``pareto.png``, and ``report.html``, the page that shows all of
    it (:func:`fourtex.analysis.report_page.write_page`). ``suite``: the suite's notes,
    sweeps, conclusion, own ``results.md``, columns and figures (default: the shared
    table and notes only); the suite writes its own figures into ``out_dir`` first, so
    the page can show them. Returns the paths written.
    """
    suite = suite or SuiteReport()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    meta = {"scene": scene_name, "size": list(rows[0].image.shape[1::-1]), "runs": runs, "frames": frames,
            "truths": truth_names(rows), "noise_floors": noise_floors(rows), "tie_floors": TIE_FLOORS,
            "reference_runs": reference_runs or runs, "heat_scale": HEAT_SCALE, "machine": machine_info()}
    heat = [heat_filename(i, r) for i, r in enumerate(rows)]
    frame = [frame_filename(i, r) for i, r in enumerate(rows)]
    data = [dict(r.to_json(), heat_map=heat[i], frame=frame[i]) for i, r in enumerate(rows)]
    p = out / "results.json"
    with atomic_path(p) as tmp:
        tmp.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n")
    written.append(p)
    p = out / "results_meta.json"
    with atomic_path(p) as tmp:
        tmp.write_text(json.dumps(meta, indent=2) + "\n")
    written.append(p)
    p = out / "results.md"
    with atomic_path(p) as tmp:
        text = suite.markdown if suite.markdown is not None else markdown(
            rows, scene_name=scene_name, runs=runs, frames=frames, reference_runs=reference_runs, suite=suite)
        tmp.write_text(text, encoding="utf-8")
    written.append(p)
    p = out / "contact_sheet.png"
    save_png(p, contact_sheet(rows))
    written.append(p)
    names = truth_names(rows)
    for i, r in enumerate(rows):
        panels = [r.errors[t] for t in names if t in r.errors] if len(names) > 1 else [r.error]
        save_png(out / heat[i], heat_panels(panels, names if len(panels) > 1 else None))
        save_png(out / frame[i], to_srgb8(r.image))
        written += [out / heat[i], out / frame[i]]
    p = out / "pareto.png"
    pareto_plot(rows, p, truths=names if len(names) > 1 else None, xlabel=suite.time)
    written.append(p)
    # Last: the page shows (or embeds) every image above and the suite's own figures, written before.
    written.append(write_page(out / "report.html", rows, meta, suite, heat_maps=heat, frames=frame,
                              notes=report_notes(rows, suite)))
    return written
