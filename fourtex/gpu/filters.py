"""Filters ``gl-fourier``, ``gl-trilinear`` and ``gl-aniso``: deferred texturing through OpenGL (docs/gpu.md).

The CPU traces the scene as for every filter (``s, t, J`` per lookup, from
:func:`fourtex.preview.pipeline.trace_scene`); the lookups are packed into a grid of
G-buffer textures -- the Jacobian (RGBA32F), the integer level-0 texel (RG32I) and
its fraction (RG32F), split from ``s, t`` in float64 -- and one full-screen fragment
pass filters every lookup; the result is read back. Invalid rows (non-finite s, t or
J) are not sent and return 0, as on the CPU.

* ``gl-fourier``: ``fourtex_fourier_texel`` (shaders/fourtex_fourier.glsl) on the
  harsh pyramid and the frequency sets -- the CPU ``fourier`` filter's rules, in
  float32 with exact integer phases. Its options (:class:`GLFourierOptions`) are
  ``fourier``'s data options (``frequencies``, ``harshness``, ``fourier_from_level``,
  ``angles``, ``rank``, ``dft``, ``stored``: the same class, so the same bounds, and a
  scene's ``[object.options.fourier]`` applies to it), plus ``glsl="450"|"es300"``
  (which shader dialect runs) and ``coordinates="texel"|"st"`` (``"st"`` runs the
  float-st entry point, which loses precision at large coordinates: a demonstration,
  not a mode to render with).
* ``gl-trilinear`` / ``gl-aniso``: ``textureGrad`` on the box pyramid with derivatives
  ``2 sigma J / (W, H)``, the GL sampler trilinear or anisotropic
  (``max_anisotropy``, shared with ``ewa``: default 16, None for the driver's limit,
  capped by it). On llvmpipe each gl-aniso lookup fills a 4x4 block of fragments one
  pixel's footprint apart (``st + 2 sigma J (i, j) / size``), as on a screen: Mesa's
  anisotropic filter takes its footprint from neighbouring fragments and ignores
  textureGrad's derivatives (:func:`aniso_block`). Magnified lookups read GL's
  magnification filter (:func:`_aniso_footprints`).

The records (:data:`GL_FOURIER`, :data:`GL_TRILINEAR`, :data:`GL_ANISO`) join
:data:`fourtex.sampling.filters.FILTERS` lazily (``register_lazy(name,
"fourtex.gpu.filters:GL_...")``), so ``sampling`` never imports this layer; importing
this module does not import moderngl. ``precision`` is accepted for the common filter
signature; the GPU computes in float32. :func:`deferred_pass` is the same pass with its
stages timed (upload, draw, read-back), for ``benchmarks/gpu.py``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from fourtex.gpu.context import build_program, context_cache, gl_context, gl_info
from fourtex.gpu.spline import sample_gl_spline
from fourtex.gpu.upload import uniform_block, upload_bundle, upload_pyramid
from fourtex.sampling.filters.contract import Contract, Filter, FilterOptions, OptionError, option
from fourtex.sampling.filters.ewa import AnisotropyOptions
from fourtex.sampling.filters.fourier import SPLINE_VARIANTS, FourierDataOptions, fourier_source
from fourtex.sampling.footprint import bounded_columns, wrap_unit

__all__ = ["GL_FOURIER", "GL_TRILINEAR", "GL_ANISO", "GLFourierOptions", "GLOptions", "GLAnisoOptions",
           "deferred_pass", "split_coords", "GL_FILTERS", "device", "aniso_block", "GLSL_DIALECTS", "MAX_BLOCK"]

#: Shader dialects a GL filter can run (docs/gpu.md).
GLSL_DIALECTS = ("450", "es300")
#: Most fragments per side of one gl-aniso lookup (block^2 fragments each).
MAX_BLOCK = 8

#: Width of the G-buffer grid (lookups fill it row by row) and most rows of one pass;
#: more lookups than one grid holds run as several passes.
GRID_WIDTH = 1024
GRID_ROWS = 4096
#: Texel indices sent to the shader are reduced modulo the largest multiple of the
#: texture size below 2^30: exact (the texture is periodic) and the shader's own
#: reduction still sees coordinates in the hundreds of millions.
_INDEX_RANGE = 1 << 30
#: Largest |J| entry the shaders see (columns scaled by a power of two, keeping their
#: direction: fourtex.sampling.footprint.bounded_columns). 2^48 texels per pixel is past
#: every LOD (W, H <= 32768: at most 16 levels) and every Gaussian response of a non-zero
#: frequency (S_k = exp(-(sigma^2/2)(2^48 2 pi / 32768)^2) = 0 in float32 for sigma >= 1e-9),
#: while the squares a driver takes of the derivatives (2 sigma J)^2 stay below float32's
#: 3.4e38 for sigma < 2^15. Without it gl-fourier gave NaN at |J| = 3.4e38 and llvmpipe's
#: textureGrad read level 0 for any |J| >= 2^64.
GL_JACOBIAN_LIMIT = 2.0 ** 48
_LINEAR, _LINEAR_MIPMAP_LINEAR, _NEAREST = 0x2601, 0x2703, 0x2600
_VERT = ("fullscreen.vert",)


def device() -> str:
    """The GL renderer the filters run on (raises :class:`fourtex.gpu.context.GLUnavailable`)."""
    return gl_info().renderer


def split_coords(s, t, width: int, height: int):
    """Level-0 texel coordinates ``u = s W - 0.5``, ``v = t H - 0.5`` split in float64.

    The whole periods of ``s`` and its wrapped part (``wrap_unit``, exact) are split
    first, ``u = (floor(s) mod M) W + (wrap(s) W - 0.5)``: the texel keeps the periods
    (reduced modulo ``M = 2^30 // W`` of them, so the float-st entry point still sees
    large coordinates) and the half texel is never lost. ``s W - 0.5`` in one step drops
    it for ``|s| >= 2^52 / W`` (at 2^63 every lookup read half a texel off).

    Returns ``texel`` (N, 2) int32 (a multiple of the size below 2^30, plus the texel)
    and ``fraction`` (N, 2) float32 in [0, 1).
    """
    out_i = np.empty((s.shape[0], 2), np.int32)
    out_f = np.empty((s.shape[0], 2), np.float32)
    for k, (x, n) in enumerate(((s, width), (t, height))):
        x = np.asarray(x, np.float64)
        periods = _INDEX_RANGE // n
        u = wrap_unit(x) * n - 0.5  # in [-0.5, n - 0.5]
        fl = np.floor(u)
        frac = (u - fl).astype(np.float32)
        up = frac >= 1.0  # float32 rounding of a fraction just below 1
        frac[up] = 0.0
        whole = np.mod(np.floor(x), periods) * n  # exact: an integer below 2^30
        out_i[:, k] = np.mod(whole + fl + up, n * periods).astype(np.int64)
        out_f[:, k] = frac
    return out_i, out_f


def _on_gpu(texture, key, upload, timings):
    """The GL objects ``upload(ctx)`` made for this texture, cached on it under ``("gl", *key)``
    and remade on another context (``texture.forget("gl")`` drops them)."""
    ctx = gl_context()

    def build():
        t0 = time.perf_counter()
        made = upload(ctx)
        timings["texture_upload"] = timings.get("texture_upload", 0.0) + time.perf_counter() - t0
        return ctx, made

    return texture.derived(("gl", *key), build, stale=lambda hit: hit[0] is not ctx)[1]


def _bundle_on_gpu(texture, key, data, timings):
    def upload(ctx):
        glb = upload_bundle(ctx, data)
        return glb, ctx.buffer(reserve=16 * 3 + 4 * glb.max_rows)

    return _on_gpu(texture, ("bundle", key), upload, timings)


def _box_on_gpu(texture, timings):
    levels = texture.box_levels()
    return _on_gpu(texture, ("box",), lambda ctx: upload_pyramid(ctx, levels, filter=(_LINEAR_MIPMAP_LINEAR, _LINEAR)),
                   timings)


def _sampler(anisotropy: float):
    """A trilinear, REPEAT sampler with this max anisotropy (cached per context)."""
    cache = context_cache().setdefault("samplers", {})
    key = float(anisotropy)
    if key not in cache:
        cache[key] = gl_context().sampler(repeat_x=True, repeat_y=True, filter=(_LINEAR_MIPMAP_LINEAR, _LINEAR),
                                          anisotropy=key)
    return cache[key]


def _gbuffer(ctx, w: int, h: int):
    """G-buffer textures and the output framebuffer of a ``w x h`` grid (cached by size)."""
    cache = context_cache().setdefault("gbuffers", {})
    if (w, h) not in cache:
        jac = ctx.texture((w, h), 4, dtype="f4")
        texel = ctx.texture((w, h), 2, dtype="i4")
        frac = ctx.texture((w, h), 2, dtype="f4")
        for tex in (jac, texel, frac):
            tex.filter = (_NEAREST, _NEAREST)
        out = ctx.texture((w, h), 4, dtype="f4")
        fbo = ctx.framebuffer(color_attachments=[out])
        cache[(w, h)] = (jac, texel, frac, fbo)
    return cache[(w, h)]


def _gbuffer_data(s, t, J, texture_size, block: int):
    """G-buffer contents (Jacobian, texel, fraction) of the grid and the fragment holding each result.

    With ``block = 1`` lookup k is fragment k of a row-major grid. With ``block = B`` it
    owns a B x B block of fragments and is written to the block's first fragment, which
    also holds its result; the pass (``deferred_box.frag``, ``ftx_block``) makes fragment
    ``(i, j)`` of the block sample at ``st + 2 sigma J (i, j) / size``, so derivatives a
    driver takes from neighbouring fragments equal the explicit ones.
    """
    n = s.shape[0]
    cols = min(GRID_WIDTH // block, n)
    k = np.arange(n)
    qx, qy = k % cols, k // cols
    w, h = block * cols, block * (-(-n // cols))
    jac = np.zeros((w * h, 4), np.float32)
    texel = np.zeros((w * h, 2), np.int32)
    frac = np.zeros((w * h, 2), np.float32)
    J = bounded_columns(J, GL_JACOBIAN_LIMIT)
    first = (block * qy) * w + block * qx
    jac[first] = np.ascontiguousarray(J).reshape(n, 4)[:, [0, 2, 1, 3]].astype(np.float32)
    texel[first], frac[first] = split_coords(s, t, *texture_size)
    return (jac, texel, frac), (w, h), first


def deferred_pass(program, textures: dict, texture_size, s, t, J, *, ubo=None, uniforms=None, block: int = 1,
                  timings: dict | None = None) -> np.ndarray:
    """Run one deferred-texturing pass over lookups ``(s, t, J)`` (all valid); returns (N, 4) float64.

    Parameters
    ----------
    program : moderngl.Program
        Built from ``fullscreen.vert`` and a ``deferred_*.frag``.
    textures : dict
        Sampler uniform name -> texture, or -> (texture, sampler).
    texture_size : (W, H)
        Level-0 size the texel coordinates refer to.
    ubo : moderngl.Buffer, optional
        Bound to the ``FourtexBundle`` block.
    uniforms : dict, optional
        Other uniforms (name -> value).
    block : int
        Give each lookup a ``block x block`` square of fragments one pixel apart (for a
        driver that takes derivatives from neighbouring fragments); 1: one fragment.
    timings : dict, optional
        Adds seconds under ``upload`` (G-buffer), ``draw`` (the pass, finished) and
        ``readback``.
    """
    timings = {} if timings is None else timings
    n = s.shape[0]
    block = int(block)
    per_pass = (GRID_WIDTH // block) * (GRID_ROWS // block)
    if n > per_pass:
        return np.concatenate([deferred_pass(program, textures, texture_size, s[i:i + per_pass], t[i:i + per_pass],
                                             J[i:i + per_pass], ubo=ubo, uniforms=uniforms, block=block,
                                             timings=timings) for i in range(0, n, per_pass)])
    if n == 0:
        return np.zeros((0, 4))
    ctx = gl_context()
    t0 = time.perf_counter()
    data, (w, h), result = _gbuffer_data(s, t, J, texture_size, block)
    jac, texel, frac, fbo = _gbuffer(ctx, w, h)
    for tex, values in zip((jac, texel, frac), data, strict=True):
        tex.write(values.tobytes())
    t1 = time.perf_counter()
    unit = 0
    for name, tex in textures.items():
        tex, sampler = tex if isinstance(tex, tuple) else (tex, None)
        tex.use(unit)
        if sampler is not None:
            sampler.use(unit)
        else:
            ctx.clear_samplers(unit, unit + 1)
        program[name].value = unit
        unit += 1
    for name, tex in (("gb_jacobian", jac), ("gb_texel", texel), ("gb_fraction", frac)):
        ctx.clear_samplers(unit, unit + 1)
        tex.use(unit)
        program[name].value = unit
        unit += 1
    for name, value in (uniforms or {}).items():
        program[name].value = value
    if ubo is not None:
        program["FourtexBundle"].binding = 0
        ubo.bind_to_uniform_block(0)
    fbo.use()
    fbo.viewport = (0, 0, w, h)
    vao = ctx.vertex_array(program, [])
    vao.render(ctx.TRIANGLES, vertices=3)
    ctx.finish()
    t2 = time.perf_counter()
    out = np.frombuffer(fbo.read(components=4, dtype="f4"), np.float32).reshape(h * w, 4)[result]
    vao.release()
    t3 = time.perf_counter()
    for k, v in (("upload", t1 - t0), ("draw", t2 - t1), ("readback", t3 - t2)):
        timings[k] = timings.get(k, 0.0) + v
    return out.astype(np.float64)


def _valid(s, t, J):
    return np.isfinite(s) & np.isfinite(t) & np.isfinite(J).all(axis=(1, 2))


@dataclass(frozen=True)
class GLFourierOptions(FourierDataOptions):
    """Options of ``gl-fourier``: ``fourier``'s data options (shared) plus the shader's.

    Attributes
    ----------
    glsl : {"450", "es300"}
        Which shader dialect runs.
    coordinates : {"texel", "st"}
        ``"st"`` runs the float-st entry point (loses precision at large coordinates).
    """

    glsl: str = option("450", "choice", choices=GLSL_DIALECTS)
    coordinates: str = option("texel", "choice", choices=("texel", "st"))


@dataclass(frozen=True)
class GLOptions(FilterOptions):
    """Options of ``gl-trilinear``: the shader dialect (``glsl``, "450" or "es300")."""

    glsl: str = option("450", "choice", choices=GLSL_DIALECTS)


@dataclass(frozen=True)
class GLAnisoOptions(AnisotropyOptions):
    """Options of ``gl-aniso``: ``max_anisotropy`` (shared with ``ewa``; None: the driver's
    limit), ``block`` (fragments per side of a lookup, :func:`aniso_block`: "auto" or
    1..MAX_BLOCK) and ``glsl``."""

    block: int | str = "auto"
    glsl: str = option("450", "choice", choices=GLSL_DIALECTS)

    def validate(self) -> None:
        b = self.block
        if b != "auto":
            if isinstance(b, (bool, np.bool_)) or not isinstance(b, (int, np.integer)) or not 1 <= b <= MAX_BLOCK:
                raise OptionError(f"option 'block' must be 'auto' or an integer in 1..{MAX_BLOCK}, got {b!r}",
                                  "block")
            object.__setattr__(self, "block", int(b))


def _run_gl_fourier(texture, s, t, J, opts: GLFourierOptions, *, sigma: float, precision: str,
                    timings: dict | None = None) -> np.ndarray:
    """Fourier texture filtering on the GPU (``fourtex_fourier.glsl``): the ``fourier`` rules in float32.

    Returns (N, C) float64; rows with non-finite s, t or J are 0.

    Raises
    ------
    fourtex.gpu.context.GLUnavailable
        No OpenGL context.
    fourtex.FourtexError
        A bundle whose layout the shader does not read.
    """
    key, data = fourier_source(texture, opts)
    timings = {} if timings is None else timings
    if getattr(data, "spline", None) is not None:  # a spline-scheme bundle (docs/gpu.md, "Spline bundles")
        if opts.coordinates != "texel":
            raise OptionError("option 'coordinates': 'st' exists for the thesis scheme's shader only",
                              "coordinates")
        return sample_gl_spline(texture, key, data, s, t, J, sigma=sigma, frequencies=opts.frequencies,
                                glsl=opts.glsl, timings=timings, deferred_pass=deferred_pass, valid=_valid,
                                on_gpu=_on_gpu)
    glb, ubo = _bundle_on_gpu(texture, key, data, timings)
    n_use = int(glb.counts.max(initial=0)) if opts.frequencies is None else opts.frequencies
    defines = {"FOURTEX_MAX_ROWS": glb.max_rows} if glb.max_rows != 1024 else {}
    if opts.coordinates == "st":
        defines["FOURTEX_DEFERRED_ST"] = None
    program = build_program(_VERT, ("fourtex_fourier.glsl", "deferred_fourier.frag"), version=opts.glsl,
                            defines=defines)
    ubo.write(uniform_block(glb, sigma=sigma, frequencies=n_use))
    ok = _valid(s, t, J)
    out = np.zeros((s.shape[0], glb.channels))
    res = deferred_pass(program, {"ftx_harsh": glb.harsh, "ftx_sets": glb.sets}, (glb.width, glb.height),
                        s[ok], t[ok], J[ok], ubo=ubo, timings=timings)
    out[ok] = res[:, : glb.channels]
    return out


def aniso_block(block="auto") -> int:
    """Fragments per side each gl-aniso lookup fills: ``"auto"`` is 4 on llvmpipe, else 1.

    Mesa's llvmpipe (22.x) takes the anisotropic filter's footprint from the
    derivatives across its 4x4 fragment blocks and ignores textureGrad's; one lookup per
    4x4 block, its fragments one pixel apart, makes the two agree. Drivers that honour
    textureGrad need 1.
    """
    if block == "auto":
        return 4 if gl_info().renderer.startswith("llvmpipe") else 1
    if isinstance(block, bool) or int(block) != block or block < 1:
        raise ValueError(f"block must be 'auto' or a positive integer, got {block!r}")
    return int(block)


def _box(texture, s, t, J, sigma, anisotropy, glsl, timings, block=1):
    timings = {} if timings is None else timings
    tex = _box_on_gpu(texture, timings)
    program = build_program(_VERT, ("fourtex_trilinear.glsl", "deferred_box.frag"), version=glsl)
    ok = _valid(s, t, J)
    out = np.zeros((s.shape[0], texture.channels))
    res = deferred_pass(program, {"ftx_box": (tex, _sampler(anisotropy))}, (texture.width, texture.height),
                        s[ok], t[ok], J[ok], uniforms={"ftx_sigma": sigma, "ftx_block": block}, block=block,
                        timings=timings)
    out[ok] = res[:, : texture.channels]
    return out


def _aniso_footprints(J, sigma, size, aniso):
    """``(magnified, J)`` for gl-aniso: which lookups GL magnifies, and J scaled down where it
    is past the top level.

    GL magnifies a lookup whose longer derivative of ``2 sigma J`` is at most one texel
    (``lambda = log2 rho <= 0``; the anisotropic ``lambda' = log2(rho / N)`` is lower still),
    and then its magnification filter applies: bilinear on level 0. llvmpipe's anisotropic
    filter (an elliptical average with a unit reconstruction term) runs there too, 0.1 from
    the bilinear value at ``J = 0``, so those lookups go through the trilinear sampler,
    which honours it. A lookup whose ``rho / N`` is past the top level (N the anisotropy,
    at most ``aniso``) reads the 1x1 level whatever its size, but llvmpipe visits every
    texel of its ellipse's bounding box: J is scaled by a power of two (its shape kept)
    until ``rho`` is at most ``2 N max(W, H)``, still past the top level.
    """
    cols = np.hypot(J[:, 0, :], J[:, 1, :]) * (2.0 * sigma)  # (N, 2): derivative lengths, texels
    with np.errstate(invalid="ignore", divide="ignore"):
        rmax, rmin = cols.max(axis=1), cols.min(axis=1)
        magnified = rmax <= 1.0
        n = np.where(rmin > 0, np.minimum(np.ceil(rmax / rmin), aniso), aniso)
        target = 2.0 * n * max(size)
        over = np.isfinite(rmax) & (rmax > target)
    J = np.array(J, dtype=np.float64)
    if over.any():
        _, e = np.frexp(rmax[over] / target[over])  # rmax / target = m 2^e, m in [0.5, 1)
        J[over] = np.ldexp(J[over], -e[:, None, None])
    return magnified, J


def _run_gl_trilinear(texture, s, t, J, opts: GLOptions, *, sigma: float, precision: str,
                      timings: dict | None = None) -> np.ndarray:
    """GL trilinear filtering (``textureGrad``, max anisotropy 1) of ``texture.box_levels()``.

    The GPU's LOD is log2 of the longer derivative vector, not the major singular
    value: lower by at most 0.5 for unequal axes (docs/gpu.md).
    """
    return _box(texture, s, t, J, sigma, 1.0, opts.glsl, timings)


def _run_gl_aniso(texture, s, t, J, opts: GLAnisoOptions, *, sigma: float, precision: str,
                  timings: dict | None = None) -> np.ndarray:
    """The GPU's anisotropic filtering (``textureGrad``, the sampler's max anisotropy) of the box pyramid.

    Magnified lookups read GL's magnification filter, bilinear (:func:`_aniso_footprints`);
    the others fill ``block x block`` fragments each (:func:`aniso_block`), ``2 sigma J``
    apart, so llvmpipe's derivatives are the lookup's own.
    """
    block = aniso_block(opts.block)
    limit = max(gl_info().max_anisotropy, 1.0)
    aniso = limit if opts.max_anisotropy is None else min(opts.max_anisotropy, limit)
    magnified, Jb = _aniso_footprints(J, sigma, (texture.width, texture.height), aniso)
    out = np.zeros((s.shape[0], texture.channels))
    if magnified.any():
        out[magnified] = _box(texture, s[magnified], t[magnified], J[magnified], sigma, 1.0, opts.glsl, timings)
    rest = ~magnified
    if rest.any():
        out[rest] = _box(texture, s[rest], t[rest], Jb[rest], sigma, aniso, opts.glsl, timings, block)
    return out


def _gl_record(name, run, options, shares, summary, contract, variants=()):
    run.device = device  # what compare's GL rows report as the renderer
    return Filter(name, run, options, summary=summary, backend="gl", precisions=("float32",), shares=shares,
                  hooks=("timings",), contract=contract, variants=variants)


#: The GL filters' records (registered lazily by fourtex.sampling.filters).
GL_FOURIER = _gl_record("gl-fourier", _run_gl_fourier, GLFourierOptions, "fourier",
                        "the fourier filter's rules in a fragment shader (float32, exact integer phases)",
                        Contract(convex=False, wide="mean", centre="bilinear", float32_bound=0.0),
                        tuple(replace(v, contract=replace(v.contract, float32_bound=0.0)) for v in SPLINE_VARIANTS))
GL_TRILINEAR = _gl_record("gl-trilinear", _run_gl_trilinear, GLOptions, "trilinear",
                          "the GPU's trilinear filter (textureGrad) on the box pyramid",
                          Contract(convex=True, wide="top-level", centre="bilinear", float32_bound=0.0))
GL_ANISO = _gl_record("gl-aniso", _run_gl_aniso, GLAnisoOptions, "ewa",
                      "the GPU's anisotropic filter (textureGrad) on the box pyramid",
                      Contract(convex=True, wide="top-level", centre="bilinear", float32_bound=0.0))
#: The GL filters, by registry name.
GL_FILTERS = {r.name: r for r in (GL_FOURIER, GL_TRILINEAR, GL_ANISO)}
