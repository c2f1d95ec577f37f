"""CPU preview renderer: a pipeline of stages assembled from what the scene asks for (docs/design.md §8).

A stage is any object with a ``name``, an ``order`` (where it runs), ``applies(scene)``
and ``run(ctx)``. :func:`build_pipeline` keeps, in order, the registered stages
whose ``applies`` is true, so an effect the scene does not ask for is never run and
costs nothing. The stages live in :mod:`fourtex.preview.stages`, one module each; the
registry is the one list of them and their orders (:func:`registered_stages`; the
tables in docs/design.md §8 and docs/architecture.md are checked against it).

A stage's order also says which *phase* it belongs to (:func:`phase`):

* ``trace`` (order <= :data:`TRACE_LAST`): makes the hits of the primary rays
  (the ``geometry`` stage);
* ``shade`` (between): turns a set of hits into composited colours. These stages run
  over *every* set of hits that becomes pixels: the render's primary rays, the deeper
  layers, sub-pixel fragments and lens rays of depth of field (:func:`shade_hits`) and
  the frames compare composes from given texels (:meth:`RenderResult.compose`);
* ``frame`` (order >= :data:`FRAME_FIRST`): works on the finished frame (depth of field).

So a new effect registers itself once with :func:`register_stage` (and its scene keys
with :func:`fourtex.preview.scene.register_key`) from a module listed in
:mod:`fourtex.preview.stages`, and every consumer honours it. Nothing here has to change
(docs/architecture.md, "Adding a render stage").

The context a stage works on (:class:`~fourtex.preview.context.RenderContext`) holds flat
buffers over the rows of one pass (for the primary rays, index ``y * W + x``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Protocol, runtime_checkable

import numpy as np

from fourtex.core.errors import FourtexError
from fourtex.core.registry import Registry
from fourtex.core.types import Size
from fourtex.preview.context import (
    FILTER_CHUNK,
    Lookup,
    RenderContext,
    RenderSettings,
    RenderStats,
    object_lookups,
)
from fourtex.preview.geometry import Camera, Hits, exact_st
from fourtex.preview.keys import SceneError
from fourtex.preview.scene import Scene
from fourtex.sampling.filters import check_filter_name

__all__ = [
    "Stage",
    "RenderContext",
    "RenderSettings",
    "RenderStats",
    "RenderResult",
    "Lookup",
    "TRACE_LAST",
    "FRAME_FIRST",
    "PHASES",
    "phase",
    "register_stage",
    "unregister_stage",
    "registered_stages",
    "build_pipeline",
    "shading_stages",
    "shade_hits",
    "render",
    "trace_scene",
    "pan_shift",
    "render_pan",
    "FILTER_CHUNK",
]

#: Stages ordered at or below this make the hits (only the render's primary rays have them).
TRACE_LAST = 10.0
#: Stages ordered at or above this work on the finished frame (10 < order < 90: shading stages).
FRAME_FIRST = 90.0
#: The phases in run order (:func:`phase`).
PHASES = ("trace", "shade", "frame")


# --------------------------------------------------------------------------- stages


@runtime_checkable
class Stage(Protocol):
    """One step of the pipeline."""

    name: str
    order: float

    def applies(self, scene: Scene) -> bool:
        """Whether this scene needs the stage (cheap; no rendering work)."""

    def run(self, ctx: RenderContext) -> None:
        """Do the work, reading and writing ``ctx``."""


#: name -> stage; a stage module registers its stage when imported (fourtex.preview.stages lists them).
STAGES: Registry = Registry("render stage")


def phase(stage: Stage) -> str:
    """``"trace"``, ``"shade"`` or ``"frame"``: what the stage's order makes it (module docstring)."""
    if stage.order <= TRACE_LAST:
        return "trace"
    return "frame" if stage.order >= FRAME_FIRST else "shade"


def register_stage(stage: Stage, *, replace: bool = False) -> Stage:
    """Add a stage to the pipeline; it runs at its ``order`` whenever ``applies(scene)``.

    Raises
    ------
    ValueError
        A stage with this name exists (and ``replace`` is false), or the object lacks
        ``name``, ``order``, ``applies`` or ``run``, or its order is not a finite number.
    """
    if not isinstance(stage, Stage):
        raise ValueError(f"{stage!r} is not a Stage (needs name, order, applies, run)")
    if isinstance(stage.order, bool) or not isinstance(stage.order, (int, float)) or not np.isfinite(stage.order):
        raise ValueError(f"stage {stage.name!r}: order must be a finite number, got {stage.order!r}")
    return STAGES.register(stage.name, stage, replace=replace)


def unregister_stage(name: str) -> None:
    """Remove a stage (no error if absent)."""
    STAGES.unregister(name)


def registered_stages() -> list[Stage]:
    """All registered stages in run order (stages with the same order run by name)."""
    return sorted((s for _, s in STAGES.loaded()), key=lambda s: (s.order, s.name))


def build_pipeline(scene: Scene) -> list[Stage]:
    """The stages this scene needs, in run order."""
    return [s for s in registered_stages() if s.applies(scene)]


def shading_stages(scene: Scene) -> list[Stage]:
    """The stages of ``scene``'s pipeline that shade a set of hits (phase ``shade``), in order."""
    return [s for s in build_pipeline(scene) if phase(s) == "shade"]


# --------------------------------------------------------------------------- results


@dataclass
class RenderResult:
    """A rendered frame and the per-pixel data behind it.

    Attributes
    ----------
    image : ndarray (H, W, C) float64 or None
        Linear light, colour premultiplied; None for :func:`trace_scene`. No NaNs.
    obj : ndarray (H, W) int32
        Object index per pixel, -1 for background.
    valid : ndarray (H, W) bool
        A hit with finite coordinates and Jacobian.
    st : ndarray (H, W, 2)
        ``(s, t)``; NaN on misses.
    J : ndarray (H, W, 2, 2)
        Level-0 texels per pixel of the pixel's texture; NaN where there is none.
    lookups : list of Lookup
        Per textured object, its valid pixels, in scene order: time any filter "over
        the same pixels" with ``(lookup.s, lookup.t, lookup.J)``.
    stats : RenderStats
    data : dict
        What stages handed on (``ctx.data``), e.g. ``data["dof"]``: the depth-of-field
        stage's method, lens, A-buffer and convergence report.
    settings : RenderSettings
        The filter override, options and precision the render (or trace) used;
        :meth:`compose` filters with them.
    """

    image: np.ndarray | None
    obj: np.ndarray
    valid: np.ndarray
    st: np.ndarray
    J: np.ndarray
    lookups: list
    stats: RenderStats
    scene: Scene
    camera: Camera
    hits: Hits
    background: np.ndarray
    data: dict = field(default_factory=dict)
    settings: RenderSettings = field(default_factory=RenderSettings)

    def compose(self, colors: dict) -> np.ndarray:
        """The frame the render gives with these filtered texels (e.g. a peer's lookups).

        Runs the scene's stages after ``geometry`` (flat colour, bump, lighting, every
        registered shading stage, then the frame stages) over this result's hits, with
        the texture stage taking the given texels instead of filtering.

        Parameters
        ----------
        colors : dict[int, ndarray (N, C_tex)]
            For each textured object index, the filtered texels of its ``Lookup`` rows
            (texture channels, premultiplied). Objects without texture keep their flat
            colour; a textured object missing from ``colors`` is filtered as the render
            filters it (``settings``). With a lens camera, the texels are the layer-0
            pixels'; depth of field filters its deeper layers itself.

        Returns
        -------
        ndarray (H, W, C)

        Raises
        ------
        ValueError
            A key that is not a textured object's index, or texels of the wrong shape.
        """
        by_object = {lk.object: lk for lk in self.lookups}
        texels = {}
        for k, out in colors.items():
            lk = by_object.get(k)
            if lk is None:
                raise ValueError(f"colors[{k!r}]: not a textured object (textured: {sorted(by_object)})")
            out = np.asarray(out, dtype=np.float64)
            if out.shape != (len(lk), lk.texture.channels):
                raise ValueError(f"colors[{lk.object}] must have shape "
                                 f"{(len(lk), lk.texture.channels)}, got {out.shape}")
            texels[k] = out
        cam = self.camera
        X, Y = cam.pixel_centers()
        ctx = _context(self.scene, cam, replace(self.settings, progress=False), self.background, self.hits, X, Y)
        ctx.lookups, ctx.texels = self.lookups, texels
        _run(ctx, [s for s in build_pipeline(self.scene) if phase(s) != "trace"], ctx.stats)
        assert ctx.image is not None  # the frame phase always writes the image
        return ctx.image.reshape(cam.height, cam.width, ctx.channels)

    def exact_uv(self, obj: int) -> Callable:
        """``exact_uv(pixel_xy (N, 2), offsets (N, M, 2)) -> (s, t) (N, M)`` for object ``obj``."""
        prim = self.scene.objects[obj].primitive
        cam = self.camera
        return lambda pixel_xy, offsets: exact_st(cam, prim, pixel_xy, offsets)


# --------------------------------------------------------------------------- passes


def _context(scene: Scene, camera: Camera, settings: RenderSettings, background: np.ndarray, hits: Hits | None,
             X, Y, origins=None) -> RenderContext:
    """A fresh context over ``hits`` (or, without hits yet, over the camera's pixels)."""
    c = scene.channels
    n = camera.width * camera.height if hits is None else hits.obj.shape[0]
    ctx = RenderContext(scene, camera, settings, c, background, hits=hits, X=X, Y=Y, origins=origins)
    ctx.color = np.zeros((n, c))
    ctx.alpha = np.zeros(n)
    return ctx


def _run(ctx: RenderContext, stages, timings: RenderStats | None) -> None:
    """Run ``stages`` on ``ctx``; their times go to ``timings`` (None: not recorded)."""
    for stage in stages:
        t0 = time.perf_counter()
        try:
            stage.run(ctx)
        except SceneError as e:
            if e.file is not None or ctx.scene.path is None:
                raise
            raise SceneError(e.reason, e.key, file=ctx.scene.path) from None  # name the scene file
        if timings is not None:
            timings.stages.append((stage.name, time.perf_counter() - t0))


def shade_hits(ctx: RenderContext, hits: Hits, X, Y, origins=None) -> np.ndarray:
    """Composited colour (M, C) of any set of hits: the scene's shading stages run over them.

    This is how a frame stage (depth of field) shades the surfaces it finds: a fresh
    context over ``hits`` (row ``i``: the ray through screen point ``(X[i], Y[i])``, from
    the camera or from ``origins[i]``) goes through :func:`shading_stages`, the same
    stages, in the same order, that shaded the render's pixels, so a surface shaded here
    has the value the pinhole render gives it wherever it is the first surface, and a
    miss row gets what a pixel that sees no surface gets. Filter warnings are given and
    non-finite filter rows are added to ``ctx.stats.filter_nonfinite``; stage times are
    part of the calling stage's.

    Parameters
    ----------
    ctx : RenderContext
        The render's context (its scene, camera, settings and background).
    hits : Hits
        M rows (misses allowed).
    X, Y : ndarray (M,)
        Screen points of the rays.
    origins : ndarray (M, 3), optional
        Per-row ray origins (lens rays); default the camera.

    Returns
    -------
    ndarray (M, C)
    """
    X = np.asarray(X, dtype=np.float64)
    Y = np.asarray(Y, dtype=np.float64)
    sub = _context(ctx.scene, ctx.camera, replace(ctx.settings, progress=False), ctx.background, hits, X, Y,
                   origins)
    sub.lookups = object_lookups(ctx.scene, sub.settings, ctx.camera, hits, X, Y)
    _run(sub, shading_stages(ctx.scene), None)
    ctx.stats.filter_nonfinite += sub.stats.filter_nonfinite
    if sub.image is None:
        raise RuntimeError("no shading stage wrote the image (is the composite stage registered?)")
    return sub.image


# --------------------------------------------------------------------------- entry points


def _prepare(scene: Scene, size, shift, settings: RenderSettings) -> RenderContext:
    if size is not None:
        scene = scene.with_size(size)
    cam = scene.camera.camera(shift=shift)
    ctx = _context(scene, cam, settings, scene.background_color(scene.channels), None, None, None)
    ctx.stats.pixels = ctx.n_pixels
    return ctx


def _render(ctx: RenderContext, stages) -> RenderResult:
    t_all = time.perf_counter()
    _run(ctx, stages, ctx.stats)
    ctx.stats.seconds = time.perf_counter() - t_all
    cam, h = ctx.camera, ctx.hits
    assert h is not None  # the geometry stage runs in every pipeline and sets the hits
    H, W = cam.height, cam.width
    J = np.full((H * W, 2, 2), np.nan)
    for lk in ctx.lookups:
        J[lk.index] = lk.J
    image = None if ctx.image is None else ctx.image.reshape(H, W, ctx.channels)
    return RenderResult(image, h.obj.reshape(H, W), h.valid.reshape(H, W), h.st.reshape(H, W, 2),
                        J.reshape(H, W, 2, 2), ctx.lookups, ctx.stats, ctx.scene, cam, h, ctx.background,
                        ctx.data, ctx.settings)


def _settings(filter, options, precision, progress, chunk) -> RenderSettings:
    if precision not in ("float64", "float32"):
        raise ValueError(f"precision must be 'float64' or 'float32', got {precision!r}")
    if filter is not None and not (isinstance(filter, str) or callable(filter)):
        raise ValueError(f"filter must be a name or a callable, got {filter!r}")
    if isinstance(filter, str):
        try:
            check_filter_name(filter)
        except ValueError as e:
            raise FourtexError(str(e), "--filter") from None
    opts = {k: dict(v) for k, v in (options or {}).items()}
    return RenderSettings(filter, opts, precision, progress, chunk)


def render(scene: Scene, *, filter: str | Callable[..., np.ndarray] | None = None,
           options: Mapping[str, Mapping[str, Any]] | None = None, precision: str = "float64",
           size: Size | None = None, shift: tuple[float, float] = (0.0, 0.0), progress: bool | None = None,
           chunk: int = FILTER_CHUNK) -> RenderResult:
    """Render a scene with the stages it asks for.

    Parameters
    ----------
    scene : Scene
    filter : str or callable, optional
        Override every object's filter (a registered name or a filter callable).
    options : dict[str, dict], optional
        Filter name -> keyword options merged over each object's options for that
        filter (e.g. ``{"fourier": {"frequencies": 64}}``).
    precision : {"float64", "float32"}
        Passed to the filters.
    size : (W, H), optional
        Override the scene's image size.
    shift : (float, float)
        Sub-pixel camera shift in pixels (see :func:`pan_shift`).
    progress : bool or None
        Progress bar: None = on a TTY, after one second; False = never.
    chunk : int
        Pixels per filter call.

    Returns
    -------
    RenderResult
        ``image`` (H, W, C) linear, never NaN; invalid pixels are background.

    Examples
    --------
    A flat-coloured ground plane under a black sky, 8 x 6 pixels:

    >>> from fourtex.preview.pipeline import render
    >>> from fourtex.preview.scene import loads_scene
    >>> scene = loads_scene('''
    ... background = [0.0, 0.0, 0.0]
    ... [camera]
    ... position = [0.0, 1.0, 0.0]
    ... look_at = [0.0, 0.0, -4.0]
    ... size = [8, 6]
    ... [[object]]
    ... type = "plane"
    ... origin = [0.0, 0.0, 0.0]
    ... edge_u = [1.0, 0.0, 0.0]
    ... edge_v = [0.0, 0.0, 1.0]
    ... infinite = true
    ... color = [0.5, 0.25, 1.0]
    ... ''')
    >>> result = render(scene, progress=False)
    >>> result.image.shape, result.image[-1, 0].tolist(), result.image[0, 0].tolist()
    ((6, 8, 3), [0.5, 0.25, 1.0], [0.0, 0.0, 0.0])
    """
    ctx = _prepare(scene, size, shift, _settings(filter, options, precision, progress, chunk))
    return _render(ctx, build_pipeline(ctx.scene))


def trace_scene(scene: Scene, *, filter=None, options=None, size=None, shift=(0.0, 0.0)) -> RenderResult:
    """Geometry only: the per-pixel (s, t), J, object id, valid mask and lookups, no filtering.

    Runs the ``trace`` phase of the pipeline. ``image`` is None; use
    :meth:`RenderResult.compose` to build the frame from outputs computed on
    ``result.lookups`` (e.g. by a peer such as OpenImageIO).
    """
    ctx = _prepare(scene, size, shift, _settings(filter, options, "float64", False, FILTER_CHUNK))
    return _render(ctx, [s for s in build_pipeline(ctx.scene) if phase(s) == "trace"])


def pan_shift(frame: int, frames: int, direction=(1.0, 1.0)) -> tuple[float, float]:
    """Camera shift in pixels of frame ``frame`` of a ``frames``-frame sub-pixel pan.

    Frame ``f`` is shifted by ``f / frames * direction``: the pan covers one step of
    ``direction`` (default one pixel along each axis) without repeating the start.
    """
    frames = int(frames)
    if frames < 1 or not 0 <= frame < frames:
        raise ValueError(f"need 0 <= frame < frames, frames >= 1; got frame={frame}, frames={frames}")
    d = np.asarray(direction, dtype=np.float64)
    if d.shape != (2,) or not np.all(np.isfinite(d)):
        raise ValueError(f"direction must be 2 finite numbers, got {direction!r}")
    return float(frame / frames * d[0]), float(frame / frames * d[1])


def render_pan(scene: Scene, frames: int, *, direction=(1.0, 1.0), **kwargs) -> Iterator[RenderResult]:
    """Yield the :class:`RenderResult` of each frame of a sub-pixel pan (see :func:`pan_shift`)."""
    for f in range(int(frames)):
        yield render(scene, shift=pan_shift(f, frames, direction), **kwargs)
