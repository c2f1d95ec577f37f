"""Compare rows of the spline scheme (docs/spline.md).

The defaults, other budgets, the isotropic base, float32, auto, and on the GPU.

The rows run the ``fourier`` filter with ``scheme="spline"`` pre-processing in memory
(cached per texture; not timed), so any scene gets them whatever its bundles hold. The
GL row joins when :mod:`fourtex.analysis.gl_rows` finds a context.
"""

from __future__ import annotations

from fourtex.analysis.machine import gl_status
from fourtex.analysis.rows import RowContext, RowSpec, register_rows

__all__ = ["spline_rows", "spline_notes", "SPLINE_BUDGETS"]

#: Memory multiples of the budget rows (the default, ``auto``, is at most 2.0).
SPLINE_BUDGETS = (1.5, 3.0)


def _row(label, options, precision="float64", sweeps=("spline",), filter_name="fourier"):
    return RowSpec(label, filter_name, {"scheme": "spline", **options}, precision, sweeps)


def spline_rows(ctx: RowContext) -> list[RowSpec]:
    """The spline rows (``ctx.quick``: the defaults only). In-memory data: the scene's bundles do not cap them."""
    rows = [_row("fourier spline", {})]
    if ctx.quick:
        return rows
    rows += [_row(f"fourier spline budget={b:g}", {"budget": b}, sweeps=("spline", "budget")) for b in SPLINE_BUDGETS]
    rows += [_row("fourier spline probes=1", {"probes": 1}, sweeps=("spline", "probes")),
             _row("fourier spline auto", {"gamma0": "auto", "gamma": "auto", "lod_shift": "auto"},
                  sweeps=("spline", "auto")),
             _row("fourier spline f32", {}, precision="float32", sweeps=("spline", "precision"))]
    if gl_status()[0] is not None:
        rows.append(_row("gl-fourier spline", {}, precision="float32", sweeps=("spline", "gl"),
                         filter_name="gl-fourier"))
    return rows


def spline_notes(rows, ctx: RowContext) -> list[str]:
    """What the spline rows are."""
    ran = [r.label for r in rows if r.spec.options.get("scheme") == "spline"]
    if not ran:
        return []
    return ["- **Spline rows** (" + ", ".join(f"`{x}`" for x in ran) + "): the spline scheme of docs/spline.md "
            "(prefiltered cubic B-spline base on every level, probes along the major axis, residual-ranked sets "
            "sized to a memory budget; defaults gamma0 0.95, gamma 1.4, lod_shift 0.5, budget auto), pre-processed "
            "in memory (untimed). `budget=` rows size the sets to that memory multiple; `probes=1` is the isotropic "
            "base; `auto` chooses gamma0, gamma and lod_shift per texture."]


register_rows("spline", spline_rows, suite="texture", notes=spline_notes)
