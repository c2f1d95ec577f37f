"""The texture compare suite: every texture filter against the two ground truths on one scene (docs/design.md §9).

It applies to every scene (priority 0). Its rows are :class:`~fourtex.analysis.rows.RowSpec`
in the row table ``ROW_TABLES["texture"]``; the built-in provider gives:

=====================================  ==========================================  =================
row                                    what                                        ``--quick``
=====================================  ==========================================  =================
``trilinear``, ``ewa``                 the baselines, float64                      yes
``trilinear f32``, ``ewa f32``         the same in float32                         no
``fourier n=N``                        N in :data:`N_SWEEP` up to what is stored   8, 64, largest
``fourier n=64 f32``                   float32                                     no
``fourier n=64 c=C``                   harshness C in :data:`HARSHNESS_SWEEP`      no
``fourier n=64 K=0``                   hybrid from level 0 (default K = 1)         no
``fourier n=64 magnitude``             rank by magnitude (default footprint)       no
``oiio-trilinear``, ``oiio-aniso``     OpenImageIO's TextureSystem, float32        yes
=====================================  ==========================================  =================

and :mod:`fourtex.analysis.gl_rows` adds the OpenGL filters. The engine is
:func:`fourtex.analysis.measure.compare_scene` (only the filter calls over the scene's
lookups are timed); the report is :func:`write_texture_report`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fourtex.analysis.measure import PEERS, compare_scene
from fourtex.analysis.metrics import max_error, rmse
from fourtex.analysis.report import SuiteReport, Sweep, ranking, write_report
from fourtex.analysis.results import SHORT, Row, truth_names
from fourtex.analysis.rows import DEFAULT_STORED, ROW_TABLES, RowContext, RowSpec, RowTable
from fourtex.analysis.suites import SUITES, Suite

__all__ = ["N_SWEEP", "HARSHNESS_SWEEP", "SWEEP_N", "FOURIER_DEFAULTS", "TEXTURE_ROWS", "builtin_rows",
           "default_rows", "row_notes", "texture_notes", "key_rows", "conclusions", "sweeps", "capped_rows_note",
           "TextureComparison", "run_texture_suite", "write_texture_report"]

#: Frequencies per set swept for the fourier filter (the thesis's hardware cap was 256).
N_SWEEP = (8, 16, 32, 64, 128, 256)
#: Harshness values ``c`` swept (docs/design.md §4; 0.8 is the default).
HARSHNESS_SWEEP = (0.5, 0.65, 0.8, 1.0)
#: ``n`` used by the harshness, hybrid-K, ranking and precision rows.
SWEEP_N = 64
#: Default in-memory pre-processing of the fourier filter (docs/design.md §4, §5).
FOURIER_DEFAULTS = {"harshness": 0.8, "fourier_from_level": 1, "rank": "footprint"}


def _fourier_row(n, *, precision="float64", sweeps=(), **pre) -> RowSpec:
    """A fourier row at ``n`` frequencies; ``pre`` holds only non-default pre-processing."""
    opts = {"frequencies": int(n)}
    opts.update(pre)
    bits = [f"n={n}"]
    names = {"harshness": "c", "fourier_from_level": "K", "rank": ""}
    for k, v in pre.items():
        bits.append(f"{v}" if names.get(k, k) == "" else f"{names.get(k, k)}={v}")
    if precision != "float64":
        bits.append("f32")
    return RowSpec("fourier " + " ".join(bits), "fourier", opts, precision, tuple(sweeps))


def builtin_rows(ctx: RowContext) -> list[RowSpec]:
    """The texture suite's own rows (the table in the module docstring)."""
    stored = ctx.stored
    ns = [n for n in N_SWEEP if n <= stored] or [stored]
    sweep_n = SWEEP_N if SWEEP_N <= stored else ns[-1]
    peers = [RowSpec("oiio-trilinear", "oiio-trilinear", precision="float32", sweeps=("peer",)),
             RowSpec("oiio-aniso", "oiio-aniso", precision="float32", sweeps=("peer",))]
    if ctx.quick:
        rows = [RowSpec("trilinear", "trilinear", sweeps=("baseline",)),
                RowSpec("ewa", "ewa", sweeps=("baseline",))]
        rows += [_fourier_row(n, sweeps=("n",)) for n in dict.fromkeys((8, sweep_n, ns[-1]))]
        return rows + peers
    rows = [RowSpec("trilinear", "trilinear", sweeps=("baseline", "precision")),
            RowSpec("trilinear f32", "trilinear", precision="float32", sweeps=("precision",)),
            RowSpec("ewa", "ewa", sweeps=("baseline", "precision")),
            RowSpec("ewa f32", "ewa", precision="float32", sweeps=("precision",))]
    for n in ns:
        sw = ("n",) + (("harshness", "K", "rank", "precision") if n == sweep_n else ())
        rows.append(_fourier_row(n, sweeps=sw))
    rows.append(_fourier_row(sweep_n, precision="float32", sweeps=("precision",)))
    for c in HARSHNESS_SWEEP:
        if c != FOURIER_DEFAULTS["harshness"]:
            rows.append(_fourier_row(sweep_n, sweeps=("harshness",), harshness=c))
    rows.append(_fourier_row(sweep_n, sweeps=("K",), fourier_from_level=0))
    rows.append(_fourier_row(sweep_n, sweeps=("rank",), rank="magnitude"))
    return rows + peers


#: The texture suite's rows: the built-in provider first, then every ``register_rows(..., suite="texture")``.
TEXTURE_ROWS = ROW_TABLES.register("texture", RowTable("texture", RowSpec))
TEXTURE_ROWS.register("builtin", builtin_rows, notes=lambda rows, ctx: capped_rows_note(ctx))


def default_rows(*, stored: int = DEFAULT_STORED, quick: bool = False) -> list[RowSpec]:
    """The texture suite's rows for textures storing ``stored`` frequencies (without the truths, always added)."""
    stored = int(stored)
    if stored < 1:
        raise ValueError(f"stored must be a positive number of frequencies, got {stored!r}")
    return TEXTURE_ROWS.rows(RowContext(quick=bool(quick), stored=stored))


def row_notes(rows, ctx: RowContext | None = None) -> list[str]:
    """Every texture row provider's notes on these measured rows, in registration order."""
    return TEXTURE_ROWS.notes(rows, ctx or RowContext())


def texture_notes(rows: list[Row], *, runs: int, reference_runs: int | None) -> list[str]:
    """How the texture suite times and measures its rows: the notes of ``results.md``."""
    names = truth_names(rows)
    lines = ["- **Timing** covers only the filter calls over the scene's texture lookups: the same "
             "(s, t, J) of the same pixels for every row. Geometry is traced once and shared; numba "
             "compilation, in-memory Fourier pre-processing and `maketx` run in an untimed warm-up. "
             "`seconds` is the median of the timed runs (the references are timed "
             f"{reference_runs or runs} time(s): they are by far the slowest rows).",
             "- **Metrics** are in linear light (peak 1 for PSNR) over the textured pixels only "
             "(background is identical in every row). `reference` is the brute-force Gaussian "
             "integral of the bilinear reconstruction (`reference` filter) with the same sigma"
             + ("; `reference bandlimited` the trigonometric interpolant under the same Gaussian "
                "(`reconstruction=\"bandlimited\"`)" if "bandlimited" in names else "")
             + ". A truth's error against itself is 0 by definition.",
             "- **Flicker**: for each frame of the pan, error = render − that frame's reference; the "
             "per-pixel temporal standard deviation of the error, RMS over the pixels textured in every frame."]
    if any(r.spec.filter_name in PEERS for r in rows):
        lines.append("- **OpenImageIO peers** (`oiio-trilinear`, `oiio-aniso`) sample a `maketx` texture of the "
                     "same source (float, periodic wrap, box filter) through `TextureSystem` with the same s, t "
                     "and derivatives (2 sigma J, see `fourtex.sampling.oiio_peer`). Their time includes **one "
                     "Python call per pixel** (the Python binding has no batched call), so it overstates what "
                     "OIIO costs inside a C++ renderer; OIIO always computes in float32.")
    pairs = []
    for r in rows:
        if r.spec.precision != "float32":
            continue
        twin = next((q for q in rows if q.spec.precision == "float64" and q.spec.filter == r.spec.filter
                     and q.spec.options == r.spec.options), None)
        if twin is not None:
            d = rmse(r.image, twin.image, mask=r.mask)
            m = max_error(r.image, twin.image, mask=r.mask)
            pairs.append(f"  - {twin.label}: float32 − float64 RMSE {d:.3g} (max {m:.3g}); RMSE vs reference "
                         f"{twin.rmse:.5g} → {r.rmse:.5g}; time {twin.seconds:.4g} s → {r.seconds:.4g} s")
    if pairs:
        lines += ["- **float32 versus float64** (same filter and options):"] + pairs
    return lines


def key_rows(rows: list[Row]) -> list[Row]:
    """The rows a conclusion is about: baselines, peers, the default fourier row and the best fourier row per truth."""
    names = truth_names(rows) or [None]
    plain = [r for r in rows if "truth" not in r.extra]
    key = [r for r in plain if {"baseline", "peer"} & set(r.spec.sweeps)]
    four = [r for r in plain if r.spec.filter_name == "fourier" and r.spec.precision == "float64"]
    key += [r for r in four if r.spec.options.get("frequencies") == SWEEP_N and len(r.spec.options) == 1]
    for t in names:
        if four:
            key.append(min(four, key=lambda r: r.metric("rmse", t)))
    return list({id(r): r for r in key}.values())


def conclusions(rows: list[Row]) -> str:
    """One line: the RMSE ranking of the key rows under each truth, and which orders hold under both."""
    return ranking(rows, key_rows(rows))


def sweeps(rows: list[Row]) -> list[Sweep]:
    """The texture suite's sweeps: fourier n, harshness, hybrid K, ranking, and the baselines, under every truth."""
    out = []
    fr = [r for r in rows if r.spec.filter_name == "fourier" and r.spec.precision == "float64"]
    names = truth_names(rows) or [None]
    short = [SHORT.get(t, t) if len(names) > 1 else "" for t in names]
    columns = ([f"RMSE {s}".strip() for s in short] + [f"flicker {s}".strip() for s in short] + ["seconds"])

    def cells(r):
        return ([r.metric("rmse", t) for t in names] + [r.metric("flicker", t) for t in names] + [r.seconds])

    def sweep(title, param, sel, key, note=""):
        if len(sel) < 2:
            return
        bests = " / ".join(key(min(sel, key=lambda r: r.metric("rmse", t))) for t in names)
        calms = " / ".join(key(min(sel, key=lambda r: r.metric("flicker", t))) for t in names)
        under = f" (under {' / '.join(names)})" if len(names) > 1 else ""
        out.append(Sweep(title, [param] + columns, [[key(r)] + cells(r) for r in sel],
                         summary=f"Lowest RMSE{under}: {bests}; lowest flicker: {calms}." + note))

    sweep("Frequencies n", "n", [r for r in fr if "n" in r.spec.sweeps], lambda r: f"n={r.spec.options['frequencies']}")
    sweep("Harshness c", "c", [r for r in fr if "harshness" in r.spec.sweeps],
          lambda r: f"c={r.spec.options.get('harshness', FOURIER_DEFAULTS['harshness'])}")
    ks = [r for r in fr if "K" in r.spec.sweeps]
    same = len(ks) > 1 and all(np.array_equal(ks[0].image, r.image) for r in ks[1:])
    sweep("Hybrid K", "K", ks,
          lambda r: f"K={r.spec.options.get('fourier_from_level', FOURIER_DEFAULTS['fourier_from_level'])}",
          " The K rows render identical images: no pixel of this scene at this size reads level 0 (every "
          "LOD >= 1), where K = 0 and K = 1 differ. Render larger or closer to see K." if same else "")
    sweep("Ranking", "rank", [r for r in fr if "rank" in r.spec.sweeps],
          lambda r: r.spec.options.get("rank", FOURIER_DEFAULTS["rank"]))
    base = [r for r in rows if "baseline" in r.spec.sweeps]
    if base:
        out.append(Sweep("Baselines", ["row"] + columns, [[r.label] + cells(r) for r in base]))
    return out


def capped_rows_note(ctx: RowContext) -> list[str]:
    """Why Fourier rows above what the textures store are not run (none when nothing is capped)."""
    skipped = [n for n in N_SWEEP if n > ctx.stored]
    if not skipped:
        return []
    names = ", ".join(f"`fourier n={n}`" for n in skipped)
    return [f"- **Fourier rows capped**: the scene's textures store {ctx.stored} frequencies per bin, so "
            f"{names} (and GL rows above n = {ctx.stored}) are not run; pre-process the bundles with "
            f"`--frequencies {N_SWEEP[-1]}` to measure them."]


def write_texture_report(rows: list[Row], out_dir, *, scene_name: str = "", runs: int = 3, frames: int = 4,
                         reference_runs: int | None = 1, notes=()):
    """The texture suite's report (:func:`fourtex.analysis.report.write_report`) with its notes, sweeps and conclusions.

    ``notes``: further markdown lines (e.g. :func:`row_notes`). Returns the paths written.
    """
    suite = SuiteReport(title="fourtex compare", measured="textured lookups", pixels="textured pixels",
                        notes=texture_notes(rows, runs=runs, reference_runs=reference_runs) + list(notes),
                        conclusion=conclusions(rows), sweeps=sweeps(rows))
    return write_report(rows, out_dir, scene_name=scene_name, runs=runs, frames=frames,
                        reference_runs=reference_runs, suite=suite)


@dataclass
class TextureComparison:
    """The texture suite's result: the measured rows (reference first), the row providers' notes
    (markdown lines) and one-line messages for the terminal (e.g. rows that could not run)."""

    rows: list
    notes: list = field(default_factory=list)
    messages: list = field(default_factory=list)


def run_texture_suite(scene, *, runs: int, frames: int, quick: bool, rows=None,
                      progress: bool | None = None) -> TextureComparison:
    """The suite's ``run``: the rows of the table (or ``rows``) through :func:`compare_scene`."""
    ctx = RowContext.for_scene(scene, quick)
    rows = TEXTURE_ROWS.rows(ctx) if rows is None else rows
    measured = compare_scene(scene, rows=rows, runs=runs, frames=frames, progress=progress)
    skipped = [n for n in N_SWEEP if n > ctx.stored]
    messages = [f"fourier n={', n='.join(map(str, skipped))} not run: the scene's textures store {ctx.stored} "
                "frequencies per bin"] if skipped else []
    return TextureComparison(measured, TEXTURE_ROWS.notes(measured, ctx), messages)


def _write(result: TextureComparison, out_dir, *, scene_name: str, runs: int, frames: int):
    return write_texture_report(result.rows, out_dir, scene_name=scene_name, runs=runs, frames=frames,
                                notes=result.notes)


SUITES.register("texture", Suite("texture", 0, lambda scene: True, run_texture_suite, _write, rows=TEXTURE_ROWS))
