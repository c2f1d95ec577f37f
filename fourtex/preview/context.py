"""What the render stages share: the context of one shading pass, its settings, statistics and texture lookups.

A :class:`RenderContext` holds flat buffers over one set of *hit rows*: the primary
rays of a render (row ``y * W + x``), the deeper layers and sub-pixel fragments of
depth of field, or its lens rays. Every stage reads and writes a context; the stage
pipeline (:mod:`fourtex.preview.pipeline`) builds one per pass (docs/design.md §8).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fourtex.preview.geometry import Camera, Hits, exact_st
from fourtex.preview.scene import Scene
from fourtex.sampling.filters import FILTERS

__all__ = [
    "FILTER_CHUNK",
    "Lookup",
    "RenderContext",
    "RenderSettings",
    "RenderStats",
    "object_lookups",
    "resolve_filter",
]

#: Pixels per filter call: bounds the filters' temporaries and paces the progress bar.
FILTER_CHUNK = 1 << 12


@dataclass
class Lookup:
    """The texture lookups of one object: its valid rows and their footprints.

    Attributes
    ----------
    object : int
        Index into ``scene.objects``.
    index : ndarray (N,) int64
        Rows of the pass's hits (flat pixel indices ``y * W + x`` for the primary rays).
    s, t : ndarray (N,)
        Normalised texture coordinates (not wrapped).
    J : ndarray (N, 2, 2)
        ``d(u, v)/d(X, Y)`` in level-0 texels per pixel of this object's texture.
    dst : ndarray (N, 2, 2)
        The same derivatives in normalised units (``ds/dX`` ...), e.g. for OpenImageIO.
    face : ndarray (N,) int8
    pixel_xy : ndarray (N, 2)
        Screen coordinates of the rays (pixel centres for the primary rays).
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

    def exact_uv(self, pixel_xy, offsets) -> tuple[np.ndarray, np.ndarray]:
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

    def exact_rows(self, rows, dX, dY) -> tuple[np.ndarray, np.ndarray]:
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
        Rows where a filter returned NaN/Inf (a filter bug); painted background. Counts
        the rows of every shading pass (depth of field's layers and lens rays too).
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
    """Everything the stages share for one shading pass (flat buffers of length N, one row per hit).

    Attributes
    ----------
    scene, camera, settings, channels, background :
        The render's; ``background`` (C,) linear.
    hits : Hits or None
        The rows of this pass (set by the ``geometry`` stage for the primary rays).
    X, Y : ndarray (N,) or None
        The screen point of each row's ray.
    origins : ndarray (N, 3) or None
        Per-row ray origins (lens rays); None: every ray starts at the camera.
    texels : dict or None
        Object index -> filtered texels ``(len(lookup), texture channels)`` to use instead
        of filtering that object's lookup (:meth:`fourtex.preview.pipeline.RenderResult.compose`).
    color, alpha : ndarray (N, C), (N,)
        Premultiplied surface colour and coverage.
    image : ndarray (N, C) or None
        The composited colour of every row (after the ``composite`` stage); the frame for
        the primary rays.
    lookups : list of Lookup
    stats : RenderStats
    data : dict
        What a stage hands to later ones (e.g. ``data["radiance"]``, ``data["dof"]``).
    """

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
    X: np.ndarray | None = None
    Y: np.ndarray | None = None
    origins: np.ndarray | None = None
    texels: dict | None = None

    @property
    def n_pixels(self) -> int:
        """Pixels of the frame (``W * H``), whatever the rows of this pass."""
        return self.camera.width * self.camera.height


def resolve_filter(settings: RenderSettings, obj) -> tuple[Any, str, dict]:
    """``(filter, name, options)`` an object is filtered with under ``settings``.

    The override filter wins over the object's; a callable override gets only the
    override options (never another filter's), a named one the object's options for
    that name with the override's merged over them. A registered filter's record says
    which option tables it reads: a GL filter also reads its CPU counterpart's (the scene's
    ``[object.options.fourier]`` applies to ``gl-fourier``).
    """
    f = settings.filter if settings.filter is not None else obj.filter
    name = f if isinstance(f, str) else getattr(f, "__name__", "custom")
    if isinstance(f, str):
        try:
            record = FILTERS.get(f)
        except ValueError:  # an extra that is not installed: the texture stage reports it
            record = None
        if record is not None:
            # The record says which tables it reads: its own and, for a GL filter, its CPU
            # counterpart's shared options ([object.options.fourier] applies to gl-fourier).
            opts = record.option_table(obj.options)
            opts.update(record.option_table(settings.options))
            return f, name, opts
    opts = obj.filter_options(name) if (settings.filter is None or isinstance(f, str)) else {}
    opts.update(settings.options.get(name, {}))
    return f, name, opts


def object_lookups(scene: Scene, settings: RenderSettings, camera: Camera, hits: Hits, X, Y) -> list[Lookup]:
    """The texture lookups of every textured object over a set of hits.

    Row ``i`` of ``hits`` is the ray through screen point ``(X[i], Y[i])``; a lookup's
    ``index`` selects rows of ``hits`` (pixels for the primary rays, fragments or lens
    rays for depth of field), so the texture stage fills colour buffers of that length.
    """
    lookups = []
    for obj in scene.objects:
        if obj.texture is None:
            continue
        idx = np.flatnonzero((hits.obj == obj.index) & hits.valid)
        dst = hits.dst[idx]
        J = dst * np.array([obj.texture.width, obj.texture.height], dtype=np.float64)[None, :, None]
        f, _, opts = resolve_filter(settings, obj)
        lookups.append(Lookup(
            object=obj.index, index=idx, s=hits.st[idx, 0].copy(), t=hits.st[idx, 1].copy(),
            J=J, dst=dst, face=hits.face[idx], pixel_xy=np.stack([X[idx], Y[idx]], axis=-1),
            filter=f, options=opts, texture=obj.texture, primitive=obj.primitive, camera=camera,
        ))
    return lookups
