"""CPU preview renderer: a pipeline of stages assembled from what the scene asks for (docs/design.md §8).

A stage is any object with a ``name``, an ``order`` (where it runs), ``applies(scene)``
and ``run(ctx)``. :func:`build_pipeline` keeps, in order, the registered stages
whose ``applies`` is true, so an effect the scene does not ask for is never run and
costs nothing. The stages live in :mod:`fourtex.preview.stages`, one module each::

    order  name       applies when                      does
    10     geometry   always                            primary rays, (s, t), J, lookups
    20     texture    some object has a texture         filters every textured pixel
    25     flat       some object has no texture        its colour
    30     bump       some object has a normal map      reflected radiance (SBM and baselines)
    40     lighting   shading is set, or a normal map   surface colour times radiance
    80     composite  always                            colour + (1 - alpha) * background

A new effect registers itself with :func:`register_stage` (and its scene keys with
:func:`fourtex.preview.scene.register_key`) from a module listed in
:mod:`fourtex.preview.stages`; order 90 is reserved for depth of field (a camera lens).
Nothing here has to change (docs/architecture.md, "Adding a render stage").

The context a stage works on (:class:`RenderContext`) holds flat per-pixel buffers
(row-major, index ``y * W + x``): the geometry ``hits``, premultiplied surface
``color`` and coverage ``alpha``, the final ``image``, the per-object ``lookups`` and
a ``data`` dict for stages to hand things on (e.g. depth layers).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol, runtime_checkable

import numpy as np

from fourtex.core.errors import FourtexError
from fourtex.core.registry import Registry
from fourtex.preview.geometry import Camera, Hits, exact_st
from fourtex.preview.scene import Scene, SceneError, known_filters

__all__ = [
    "Stage",
    "RenderContext",
    "RenderStats",
    "RenderResult",
    "Lookup",
    "register_stage",
    "unregister_stage",
    "registered_stages",
    "build_pipeline",
    "render",
    "trace_scene",
    "pan_shift",
    "render_pan",
    "FILTER_CHUNK",
]

#: Pixels per filter call: bounds the filters' temporaries and paces the progress bar.
FILTER_CHUNK = 1 << 12


# --------------------------------------------------------------------------- stages


@runtime_checkable
class Stage(Protocol):
    """One step of the pipeline."""

    name: str
    order: float

    def applies(self, scene: Scene) -> bool:
        """Whether this scene needs the stage (cheap; no rendering work)."""

    def run(self, ctx: "RenderContext") -> None:
        """Do the work, reading and writing ``ctx``."""


#: name -> stage; a stage module registers its stage when imported (fourtex.preview.stages lists them).
STAGES: Registry = Registry("render stage")


def register_stage(stage: Stage, *, replace: bool = False) -> Stage:
    """Add a stage to the pipeline; it runs at its ``order`` whenever ``applies(scene)``.

    Raises
    ------
    ValueError
        A stage with this name exists (and ``replace`` is false), or the object lacks
        ``name``, ``order``, ``applies`` or ``run``.
    """
    if not isinstance(stage, Stage):
        raise ValueError(f"{stage!r} is not a Stage (needs name, order, applies, run)")
    return STAGES.register(stage.name, stage, replace=replace)


def unregister_stage(name: str) -> None:
    """Remove a stage (no error if absent)."""
    STAGES.unregister(name)


def registered_stages() -> list[Stage]:
    """All registered stages in run order."""
    return sorted((s for _, s in STAGES.loaded()), key=lambda s: (s.order, s.name))


def build_pipeline(scene: Scene) -> list[Stage]:
    """The stages this scene needs, in run order."""
    return [s for s in registered_stages() if s.applies(scene)]


# --------------------------------------------------------------------------- data


@dataclass
class Lookup:
    """The texture lookups of one object: its valid pixels and their footprints.

    Attributes
    ----------
    object : int
        Index into ``scene.objects``.
    index : ndarray (N,) int64
        Flat pixel indices ``y * W + x``.
    s, t : ndarray (N,)
        Normalised texture coordinates (not wrapped).
    J : ndarray (N, 2, 2)
        ``d(u, v)/d(X, Y)`` in level-0 texels per pixel of this object's texture.
    dst : ndarray (N, 2, 2)
        The same derivatives in normalised units (``ds/dX`` ...), e.g. for OpenImageIO.
    face : ndarray (N,) int8
    pixel_xy : ndarray (N, 2)
        Screen coordinates of the pixel centres.
    filter : str or callable
        The filter this render uses for the object.
    options : dict
        Its keyword options (scene options merged with overrides).
    texture, primitive, camera :
        What the exact-ray hooks (:meth:`ray_uv`, :meth:`exact_uv`) cast against.
    """

    object: int
    index: np.ndarray
    s: np.ndarray
    t: np.ndarray
    J: np.ndarray
    dst: np.ndarray
    face: np.ndarray
    pixel_xy: np.ndarray
    filter: Any
    options: dict
    texture: Any = None
    primitive: Any = None
    camera: Camera | None = None

    def __len__(self) -> int:
        return self.index.shape[0]

    def exact_uv(self, pixel_xy, offsets):
        """Exact-ray texture coordinates around pixels of this object.

        ``pixel_xy (K, 2)`` screen points, ``offsets (K, M, 2)`` pixels; returns
        ``(s, t)`` each ``(K, M)`` (see :func:`fourtex.preview.geometry.exact_st`).
        """
        return exact_st(self.camera, self.primitive, pixel_xy, offsets)

    def ray_uv(self, offset: int = 0) -> Callable:
        """The reference filter's exact-ray callable for rows ``offset:`` of this lookup.

        ``ray_uv(index (M,), dX (M,), dY (M,)) -> (s, t)`` each (M,): the ray through
        pixel ``offset + index``'s centre plus ``(dX, dY)`` pixels, intersected with the
        face hit at that centre (contract of :func:`fourtex.sampling.filters.reference.sample_reference`).
        NaN where the ray misses (only possible on a sphere).
        """
        def ray_uv(index, dX, dY):
            rows = offset + np.asarray(index, dtype=np.intp)
            off = np.stack([np.asarray(dX, float), np.asarray(dY, float)], axis=-1)[:, None, :]
            s, t = exact_st(self.camera, self.primitive, self.pixel_xy[rows], off, face=self.face[rows])
            return s[:, 0], t[:, 0]

        return ray_uv

    def exact_rows(self, rows, dX, dY):
        """Exact-ray ``(s, t)`` for lookup rows ``rows (K,)`` at screen offsets ``dX, dY (K, M)``.

        The face is the one hit at each pixel centre, so box footprints stay on one face.
        """
        rows = np.asarray(rows, dtype=np.intp)
        off = np.stack(np.broadcast_arrays(np.asarray(dX, float), np.asarray(dY, float)), axis=-1)
        return exact_st(self.camera, self.primitive, self.pixel_xy[rows], off, face=self.face[rows])


@dataclass
class RenderStats:
    """What ran and what it found.

    Attributes
    ----------
    stages : list of (name, seconds)
    pixels, hits, misses, invalid : int
        ``invalid``: hits with non-finite coordinates or Jacobian (horizon, poles),
        painted background.
    invalid_by_object : dict[int, int]
    filter_nonfinite : int
        Pixels where a filter returned NaN/Inf (a filter bug); painted background.
    seconds : float
        Wall time of the whole render.
    """

    stages: list = field(default_factory=list)
    pixels: int = 0
    hits: int = 0
    misses: int = 0
    invalid: int = 0
    invalid_by_object: dict = field(default_factory=dict)
    filter_nonfinite: int = 0
    seconds: float = 0.0

    @property
    def stage_names(self) -> list[str]:
        return [n for n, _ in self.stages]

    def format(self) -> str:
        """A short human-readable report (what ``--stats`` prints)."""
        lines = ["stages:"]
        for name, sec in self.stages:
            lines.append(f"  {name:<12s} {sec * 1e3:10.1f} ms")
        lines.append(f"  {'total':<12s} {self.seconds * 1e3:10.1f} ms")
        lines.append(f"pixels: {self.pixels}  hits: {self.hits}  misses: {self.misses}  "
                     f"invalid: {self.invalid}")
        for k, v in sorted(self.invalid_by_object.items()):
            if v:
                lines.append(f"  invalid on object[{k}]: {v}")
        if self.filter_nonfinite:
            lines.append(f"filter returned non-finite values for {self.filter_nonfinite} pixels")
        return "\n".join(lines)


@dataclass
class RenderSettings:
    """Per-render overrides.

    filter : str or callable or None
        Use this filter for every textured object (a registered name, or a callable
        with the filter signature ``fn(texture, s, t, J, *, sigma, precision, **options)``).
    options : dict[str, dict]
        Filter name -> keyword options merged over the objects' own.
    precision : {"float64", "float32"}
    progress : bool or None
        None: a progress bar on a TTY for renders over a second; False: never.
    chunk : int
        Pixels per filter call.
    """

    filter: Any = None
    options: dict = field(default_factory=dict)
    precision: str = "float64"
    progress: bool | None = None
    chunk: int = FILTER_CHUNK


@dataclass
class RenderContext:
    """Everything the stages share for one render (flat buffers of length N = W*H)."""

    scene: Scene
    camera: Camera
    settings: RenderSettings
    channels: int
    background: np.ndarray
    hits: Hits | None = None
    color: np.ndarray | None = None
    alpha: np.ndarray | None = None
    image: np.ndarray | None = None
    lookups: list = field(default_factory=list)
    stats: RenderStats = field(default_factory=RenderStats)
    data: dict = field(default_factory=dict)

    @property
    def n_pixels(self) -> int:
        return self.camera.width * self.camera.height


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

    def compose(self, colors: dict) -> np.ndarray:
        """Assemble an image from per-object filter outputs (e.g. a peer's lookups).

        Parameters
        ----------
        colors : dict[int, ndarray (N, C_tex)]
            For each textured object index, the filtered texels of its ``Lookup`` rows
            (texture channels, premultiplied). Objects without texture keep their flat
            colour; missing objects are painted as by this render.

        Returns
        -------
        ndarray (H, W, C)
        """
        n = self.camera.width * self.camera.height
        c = self.background.shape[0]
        color = np.zeros((n, c))
        alpha = np.zeros(n)
        flat_colors(self.scene, self.hits, color, alpha, c)
        for lk in self.lookups:
            if lk.object in colors:
                out = np.asarray(colors[lk.object], dtype=np.float64)
                if out.shape != (len(lk), lk.texture.channels):
                    raise ValueError(f"colors[{lk.object}] must have shape "
                                     f"{(len(lk), lk.texture.channels)}, got {out.shape}")
                store_texels(self.scene.objects[lk.object], lk, out, color, alpha, c)
            elif self.image is not None:
                color[lk.index] = self.image.reshape(n, c)[lk.index]
                alpha[lk.index] = 1.0
        img = color + (1.0 - alpha)[:, None] * self.background
        return img.reshape(self.camera.height, self.camera.width, c)

    def exact_uv(self, obj: int) -> Callable:
        """``exact_uv(pixel_xy (N, 2), offsets (N, M, 2)) -> (s, t) (N, M)`` for object ``obj``."""
        prim = self.scene.objects[obj].primitive
        cam = self.camera
        return lambda pixel_xy, offsets: exact_st(cam, prim, pixel_xy, offsets)


# --------------------------------------------------------------------------- helpers


def _tint(obj, c: int) -> np.ndarray:
    t = np.asarray(obj.color, dtype=np.float64)
    return np.repeat(t, c) if t.shape[0] == 1 else t


def _to_output(out: np.ndarray, c: int, alpha_channel: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Texture channels (N, Ct) -> premultiplied colour (N, c) and coverage (N,).

    ``alpha_channel``: the texture's (the last channel, or -1; None: the last of 2 or 4,
    the convention of arrays without a recorded alpha). Colour channels beyond ``c``
    are dropped (``R, G, B, Z``), missing ones are 0 (``U, V`` shows as red and green);
    one colour channel is grey, and a texture of alpha alone is white coverage.
    """
    ct = out.shape[1]
    if alpha_channel is None:
        alpha_channel = ct - 1 if ct in (2, 4) else -1
    if alpha_channel >= 0:
        col, a = out[:, :-1], out[:, -1]
    else:
        col, a = out, np.ones(out.shape[0])
    if col.shape[1] == 0:  # alpha only: premultiplied white
        col = out[:, -1:]
    if col.shape[1] != c:
        if col.shape[1] == 1:
            col = np.repeat(col, c, axis=1)
        elif col.shape[1] > c:
            col = col[:, :c]
        else:
            col = np.concatenate([col, np.zeros((col.shape[0], c - col.shape[1]))], axis=1)
    return col, a


def store_texels(obj, lk: Lookup, out, color, alpha, c) -> int:
    """Write filtered texels into the colour buffers; returns the count of bad rows."""
    col, a = _to_output(out, c, getattr(lk.texture, "alpha_channel", None))
    bad = ~(np.isfinite(col).all(axis=1) & np.isfinite(a))
    col = col * _tint(obj, c)
    if bad.any():
        col = np.where(bad[:, None], 0.0, col)
        a = np.where(bad, 0.0, a)
    color[lk.index] = col
    alpha[lk.index] = a
    return int(bad.sum())


def flat_colors(scene, hits, color, alpha, c):
    for obj in scene.objects:
        if obj.texture is None:
            m = np.flatnonzero((hits.obj == obj.index) & hits.valid)
            color[m] = _tint(obj, c)
            alpha[m] = 1.0




def resolve_filter(settings: RenderSettings, obj):
    f = settings.filter if settings.filter is not None else obj.filter
    name = f if isinstance(f, str) else getattr(f, "__name__", "custom")
    opts = obj.filter_options(name) if (settings.filter is None or isinstance(f, str)) else {}
    opts.update(settings.options.get(name, {}))
    return f, name, opts


# --------------------------------------------------------------------------- entry points


def _prepare(scene: Scene, size, shift, settings) -> RenderContext:
    if size is not None:
        scene = scene.with_size(size)
    cam = scene.camera.camera(shift=shift)
    c = scene.channels
    bg = scene.background_color(c)
    ctx = RenderContext(scene, cam, settings, c, bg)
    n = ctx.n_pixels
    ctx.stats.pixels = n
    ctx.color = np.zeros((n, c))
    ctx.alpha = np.zeros(n)
    return ctx


def _run(ctx: RenderContext, stages) -> None:
    t_all = time.perf_counter()
    for stage in stages:
        t0 = time.perf_counter()
        try:
            stage.run(ctx)
        except SceneError as e:
            if e.file is not None or ctx.scene.path is None:
                raise
            raise SceneError(e.reason, e.key, file=ctx.scene.path) from None  # name the scene file
        ctx.stats.stages.append((stage.name, time.perf_counter() - t0))
    ctx.stats.seconds = time.perf_counter() - t_all


def _result(ctx: RenderContext) -> RenderResult:
    cam, h = ctx.camera, ctx.hits
    H, W = cam.height, cam.width
    J = np.full((H * W, 2, 2), np.nan)
    for lk in ctx.lookups:
        J[lk.index] = lk.J
    image = None if ctx.image is None else ctx.image.reshape(H, W, ctx.channels)
    return RenderResult(image, h.obj.reshape(H, W), h.valid.reshape(H, W), h.st.reshape(H, W, 2),
                        J.reshape(H, W, 2, 2), ctx.lookups, ctx.stats, ctx.scene, cam, h, ctx.background,
                        ctx.data)


def _settings(filter, options, precision, progress, chunk) -> RenderSettings:
    if precision not in ("float64", "float32"):
        raise ValueError(f"precision must be 'float64' or 'float32', got {precision!r}")
    if filter is not None and not (isinstance(filter, str) or callable(filter)):
        raise ValueError(f"filter must be a name or a callable, got {filter!r}")
    if isinstance(filter, str):
        known = known_filters()
        if filter not in known:
            raise FourtexError(f"unknown filter {filter!r} (one of: {', '.join(known)})", "--filter")
    opts = {k: dict(v) for k, v in (options or {}).items()}
    return RenderSettings(filter, opts, precision, progress, chunk)


def render(scene: Scene, *, filter=None, options=None, precision: str = "float64", size=None,
           shift=(0.0, 0.0), progress: bool | None = None, chunk: int = FILTER_CHUNK) -> RenderResult:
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
    """
    ctx = _prepare(scene, size, shift, _settings(filter, options, precision, progress, chunk))
    _run(ctx, build_pipeline(ctx.scene))
    return _result(ctx)


def trace_scene(scene: Scene, *, filter=None, options=None, size=None, shift=(0.0, 0.0)) -> RenderResult:
    """Geometry only: the per-pixel (s, t), J, object id, valid mask and lookups, no filtering.

    ``image`` is None; use :meth:`RenderResult.compose` to build an image from outputs
    computed on ``result.lookups`` (e.g. by a peer such as OpenImageIO).
    """
    ctx = _prepare(scene, size, shift, _settings(filter, options, "float64", False, FILTER_CHUNK))
    _run(ctx, [STAGES.get("geometry")])
    return _result(ctx)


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


def render_pan(scene: Scene, frames: int, *, direction=(1.0, 1.0), **kwargs):
    """Yield the :class:`RenderResult` of each frame of a sub-pixel pan (see :func:`pan_shift`)."""
    for f in range(int(frames)):
        yield render(scene, shift=pan_shift(f, frames, direction), **kwargs)
