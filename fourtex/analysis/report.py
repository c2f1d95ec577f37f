"""The compare report every suite writes: results.json/.md, results_meta.json, contact sheet, heat maps, Pareto plot.

:func:`write_report` writes the measured rows of any suite; what differs between
suites (the notes on how rows are timed and measured, the sweeps, the conclusion, a
suite's own ``results.md``) comes in a :class:`SuiteReport`. Every file goes to a
temporary name and is renamed into place (``fourtex.io.atomic``).
"""

from __future__ import annotations

import json
import math
import os
import platform
import re
from dataclasses import dataclass, field
from pathlib import Path

from fourtex.analysis.plots import HEAT_SCALE, contact_sheet, heat_panels, pareto_plot, save_png
from fourtex.analysis.results import TIE_FLOORS, Row, fmt, noise_floors, tie_order, ties, truth_names
from fourtex.io.atomic import atomic_path

__all__ = ["SuiteReport", "SHORT", "heat_filename", "ranking", "markdown", "write_report"]

#: Short names of the truths in table headers.
SHORT = {"bilinear": "bil", "bandlimited": "bl"}


@dataclass
class SuiteReport:
    """What a suite adds to the shared report.

    Attributes
    ----------
    title : str
        Heading of ``results.md`` (followed by ``": scene name"``).
    measured : str
        What is measured per frame, for the first line (``"textured lookups"``).
    pixels : str
        The pixels the metrics and noise floors cover (``"textured pixels"``).
    notes : list of str
        Markdown lines of the notes section, after the truths' noise floors: how this
        suite times and measures its rows.
    conclusion : str
        One markdown line under the summary (e.g. :func:`ranking`).
    sweeps : list of str
        Markdown lines of a ``## Sweeps`` section (none: no section).
    markdown : str, optional
        The suite's own ``results.md``, replacing the shared one.
    """

    title: str = "fourtex compare"
    measured: str = "measured pixels"
    pixels: str = "measured pixels"
    notes: list = field(default_factory=list)
    conclusion: str = ""
    sweeps: list = field(default_factory=list)
    markdown: str | None = None


def _slug(i: int, label: str) -> str:
    return f"{i:02d}_" + re.sub(r"[^A-Za-z0-9.=-]+", "_", label).strip("_").replace("=", "")


def heat_filename(i: int, row: Row) -> str:
    """File name of row ``i``'s error heat map."""
    return f"error_{_slug(i, row.label)}.png"


def ranking(rows: list[Row], key: list[Row]) -> str:
    """One line: the RMSE ranking of the ``key`` rows under each truth, and which orders hold under all of them.

    Two rows closer than ``TIE_FLOORS`` noise floors of a truth are tied under it (``≈``).
    """
    names = truth_names(rows)
    if len(names) < 2:
        return ""
    floors = noise_floors(rows)

    def order(a, b, t):
        return tie_order(a, b, t, floors.get(t, 0.0))

    ranks = []
    for t in names:
        srt = sorted(key, key=lambda r: r.metric("rmse", t))
        txt = srt[0].label + f" {srt[0].metric('rmse', t):.3g}" if srt else ""
        for a, b in zip(srt, srt[1:]):
            txt += f" {'≈' if order(a, b, t) == '≈' else '<'} {b.label} {b.metric('rmse', t):.3g}"
        ranks.append(f"{t}: {txt}")
    differ = []
    for i, a in enumerate(key):
        for b in key[i + 1:]:
            o = [order(a, b, t) for t in names]
            if len(set(o)) > 1:
                differ.append(f"{a.label} vs {b.label} (" + ", ".join(f"{t} {x}" for t, x in zip(names, o)) + ")")
    tail = ("every pairwise order holds under both truths" if not differ else
            "orders that hold under only one truth or tie under one: " + "; ".join(differ))
    return "**Conclusions** (RMSE, key rows) — " + "; ".join(ranks) + ". " + tail[0].upper() + tail[1:] + "."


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


def _image_notes(rows: list[Row]) -> list[str]:
    names = truth_names(rows)
    return [f"- **Heat maps** (`error_NN_*.png`): max over channels of |render − reference| per pixel, "
            f"linear light, colour map *inferno* on the fixed scale 0 (black) to {HEAT_SCALE} (yellow); "
            "larger errors saturate. Background pixels are 0."
            + (" One panel per truth, left to right: " + ", ".join(names) + "." if len(names) > 1 else ""),
            "- **Contact sheet**: each row's frame, sRGB; the label shows the row and its RMSE.",
            "- **Pareto plot**: RMSE versus seconds, log axes"
            + (", one panel per truth" if len(names) > 1 else "")
            + "; the references are the dashed vertical lines."]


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
    lines += ["", "## Notes", ""] + _truths_notes(rows, suite.pixels) + list(suite.notes) + _image_notes(rows)
    if suite.sweeps:
        lines += ["", "## Sweeps", ""] + list(suite.sweeps)
    lines.append("")
    return "\n".join(lines)


def write_report(rows: list[Row], out_dir, *, scene_name: str = "", runs: int = 3, frames: int = 4,
                 reference_runs: int | None = 1, suite: SuiteReport | None = None) -> list[Path]:
    """Write ``results.json``, ``results_meta.json``, ``results.md``, ``contact_sheet.png``, heat maps, ``pareto.png``.

    ``rows``: measured rows, the truths first. ``suite``: the suite's notes, sweeps,
    conclusion or own ``results.md`` (default: the shared table and notes only).
    Returns the paths written.
    """
    suite = suite or SuiteReport()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    meta = {"scene": scene_name, "size": list(rows[0].image.shape[1::-1]), "runs": runs, "frames": frames,
            "truths": truth_names(rows), "noise_floors": noise_floors(rows), "tie_floors": TIE_FLOORS,
            "reference_runs": reference_runs or runs, "heat_scale": HEAT_SCALE,
            "machine": {"cpus": os.cpu_count(), "python": platform.python_version()}}
    data = [dict(r.to_json(), heat_map=heat_filename(i, r)) for i, r in enumerate(rows)]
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
        p = out / heat_filename(i, r)
        panels = [r.errors[t] for t in names if t in r.errors] if len(names) > 1 else [r.error]
        save_png(p, heat_panels(panels, names if len(panels) > 1 else None))
        written.append(p)
    p = out / "pareto.png"
    pareto_plot(rows, p, truths=names if len(names) > 1 else None)
    written.append(p)
    return written
