"""Compare rows of the OpenGL filters (gl-trilinear, gl-aniso, gl-fourier) when a context can be made (docs/gpu.md).

The rows name the filters by their registry names, so this module does not import
:mod:`fourtex.gpu` (a peer layer): :func:`fourtex.analysis.machine.gl_status` looks up the
lazily registered filter, whose ``device()`` says which renderer runs it -- or raises, and
the reason goes into the report instead of the rows.
"""

from __future__ import annotations

from fourtex.analysis.machine import gl_status
from fourtex.analysis.rows import RowContext, RowSpec, register_rows

__all__ = ["GL_FILTER_NAMES", "GL_N_SWEEP", "gl_rows", "gl_notes"]

GL_FILTER_NAMES = ("gl-trilinear", "gl-aniso", "gl-fourier")
#: Frequencies per set of the gl-fourier rows (capped by what is stored); --quick keeps 64.
GL_N_SWEEP = (8, 64, 256)


def gl_rows(ctx: RowContext) -> list[RowSpec]:
    """The GL rows, or none when no context can be made."""
    renderer, _ = gl_status()
    if renderer is None:
        return []
    stored = ctx.stored
    ns = [n for n in GL_N_SWEEP if n <= stored] or [stored]
    if ctx.quick:
        ns = [64 if 64 <= stored else ns[-1]]
    rows = [RowSpec("gl-trilinear", "gl-trilinear", precision="float32", sweeps=("gl",)),
            RowSpec("gl-aniso", "gl-aniso", precision="float32", sweeps=("gl",))]
    rows += [RowSpec(f"gl-fourier n={n}", "gl-fourier", {"frequencies": n}, "float32", ("gl",)) for n in ns]
    return rows


def gl_notes(rows, ctx: RowContext) -> list[str]:
    """Which GL renderer ran the rows, or why there are none."""
    renderer, reason = gl_status()
    if renderer is None:
        return [f"- **OpenGL rows** (`gl-trilinear`, `gl-aniso`, `gl-fourier`): none, {reason}."]
    ran = [r.label for r in rows if r.spec.filter_name in GL_FILTER_NAMES]
    if not ran:
        return []
    return [f"- **OpenGL rows** ({', '.join(f'`{x}`' for x in ran)}) ran on the GL renderer `{renderer}`: "
            "deferred texturing, the same lookups uploaded as float textures (Jacobian, integer texel, "
            "fraction), one full-screen fragment pass, read back. Their seconds include that upload and the "
            "read-back; the bundle's textures are uploaded in the untimed warm-up. float32 on the GPU. "
            "On a software renderer (llvmpipe) the times show the shaders' cost structure, not a GPU's."]


register_rows("gl", gl_rows, notes=gl_notes)
