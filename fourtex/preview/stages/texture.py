"""Stages ``texture`` (order 20) and ``flat`` (25): filtered texels of textured objects, the flat colour of the others."""

from __future__ import annotations

import sys
import warnings

import numpy as np
from tqdm import tqdm

from fourtex.preview.pipeline import RenderContext, flat_colors, register_stage, store_texels
from fourtex.preview.scene import Scene, SceneError
from fourtex.sampling.filters import FILTERS, get_filter

__all__ = ["TextureStage", "FlatStage", "FilterUnavailable", "filter_lookups", "warn_nonfinite"]


class FilterUnavailable(RuntimeError):
    """A registered filter whose implementation cannot be loaded (an install problem)."""


def _filter_function(f, obj):
    """The callable behind a filter name (or the callable itself)."""
    if callable(f):
        return f
    if f not in FILTERS:
        raise SceneError(f"unknown filter {f!r} (one of: {', '.join(sorted(FILTERS))})", f"{obj.key}.filter")
    try:
        return get_filter(f)
    except ValueError as e:
        raise FilterUnavailable(str(e)) from e


def _call_filter(f, texture, s, t, J, *, sigma, precision, options):
    return f(texture, s, t, J, sigma=sigma, precision=precision, **options)


def _progress(ctx: RenderContext, total: int, desc: str):
    if ctx.settings.progress is False or total == 0:
        return None

    # disable=None hides the bar when stderr is not a TTY; delay=1 shows it only for
    # renders that take more than a second.
    disable = None if ctx.settings.progress is None else False
    return tqdm(total=total, desc=desc, unit="px", unit_scale=True, delay=1.0, disable=disable,
                file=sys.stderr, leave=False)


def filter_lookups(scene: Scene, settings, lookups, color, alpha, channels: int, *, bar=None) -> int:
    """Filter every lookup and store premultiplied colour and coverage at its rows.

    ``color (N, channels)`` and ``alpha (N,)`` are indexed by the lookups' ``index``
    (pixels of the primary rays, or fragment / lens-ray rows for depth of field).
    Returns the number of rows a filter returned non-finite values for (painted
    background). ``bar``: an optional progress bar updated per chunk.
    """
    chunk = max(1, int(settings.chunk))
    nonfinite = 0
    for lk in lookups:
        obj = scene.objects[lk.object]
        fn = _filter_function(lk.filter, obj)
        out = np.empty((len(lk), obj.texture.channels))
        exact = lk.filter == "reference" and lk.options.get("exact") and "ray_uv" not in lk.options
        for lo in range(0, len(lk), chunk):
            sl = slice(lo, lo + chunk)
            # The reference's exact-ray mode casts its sample rays through this scene.
            opts = {**lk.options, "ray_uv": lk.ray_uv(lo)} if exact else lk.options
            try:
                out[sl] = _call_filter(fn, obj.texture, lk.s[sl], lk.t[sl], lk.J[sl],
                                       sigma=scene.sigma, precision=settings.precision,
                                       options=opts)
            except (TypeError, ValueError, OverflowError) as e:
                if not lk.options:
                    raise
                # Unknown or bad filter options are scene errors; name the key.
                name = lk.filter if isinstance(lk.filter, str) else "custom"
                raise SceneError(f"filter {name!r} rejected its options {lk.options}: {e}",
                                 f"{obj.key}.options.{name}") from e
            if bar is not None:
                bar.update(min(chunk, len(lk) - lo))
        nonfinite += store_texels(obj, lk, out, color, alpha, channels)
    return nonfinite


def warn_nonfinite(count: int) -> None:
    """The warning a render gives when filters returned NaN/Inf for ``count`` pixels."""
    if count:
        warnings.warn(f"filters returned non-finite values for {count} "
                      "pixels (painted background)", RuntimeWarning, stacklevel=3)


class TextureStage:
    """Filter every textured pixel with its object's (or the override) filter."""

    name = "texture"
    order = 20.0

    def applies(self, scene: Scene) -> bool:
        return any(o.texture is not None for o in scene.objects)

    def run(self, ctx: RenderContext) -> None:
        total = sum(len(lk) for lk in ctx.lookups)
        bar = _progress(ctx, total, "filtering")
        try:
            ctx.stats.filter_nonfinite += filter_lookups(ctx.scene, ctx.settings, ctx.lookups, ctx.color,
                                                         ctx.alpha, ctx.channels, bar=bar)
        finally:
            if bar is not None:
                bar.close()
        warn_nonfinite(ctx.stats.filter_nonfinite)


class FlatStage:
    """Objects without a texture show their flat colour."""

    name = "flat"
    order = 25.0

    def applies(self, scene: Scene) -> bool:
        return any(o.texture is None for o in scene.objects)

    def run(self, ctx: RenderContext) -> None:
        flat_colors(ctx.scene, ctx.hits, ctx.color, ctx.alpha, ctx.channels)


register_stage(TextureStage())
register_stage(FlatStage())
