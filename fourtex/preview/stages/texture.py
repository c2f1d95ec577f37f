"""Stages ``texture`` (order 20) and ``flat`` (25): filtered texels of textured objects, the flat colour of the
others."""

from __future__ import annotations

import sys
import warnings

import numpy as np
from tqdm import tqdm

from fourtex.preview.context import Lookup, RenderContext, RenderSettings
from fourtex.preview.keys import SceneError
from fourtex.preview.pipeline import register_stage
from fourtex.preview.scene import ObjectSpec, Scene
from fourtex.sampling.filters import check_filter_name, get_filter

__all__ = ["TextureStage", "FlatStage", "FilterUnavailable", "filter_lookup", "store_texels", "flat_colors",
           "warn_nonfinite"]


class FilterUnavailable(RuntimeError):
    """A registered filter whose implementation cannot be loaded (an install problem)."""


def _filter_function(f, obj: ObjectSpec):
    """The callable behind a filter name (or the callable itself)."""
    if callable(f):
        return f
    try:
        check_filter_name(f)
    except ValueError as e:
        raise SceneError(str(e), f"{obj.key}.filter") from None
    try:
        return get_filter(f)
    except ValueError as e:
        raise FilterUnavailable(str(e)) from e


def _progress(ctx: RenderContext, total: int, desc: str):
    if ctx.settings.progress is False or total == 0:
        return None

    # disable=None hides the bar when stderr is not a TTY; delay=1 shows it only for
    # renders that take more than a second.
    disable = None if ctx.settings.progress is None else False
    return tqdm(total=total, desc=desc, unit="px", unit_scale=True, delay=1.0, disable=disable,
                file=sys.stderr, leave=False)


def _exact_ray(lk: Lookup) -> bool:
    return lk.filter == "reference" and bool(lk.options.get("exact"))


def filter_lookup(scene: Scene, settings: RenderSettings, lk: Lookup, *, bar=None) -> np.ndarray:
    """The filtered texels ``(len(lk), texture channels)`` of one lookup, in chunks of ``settings.chunk``.

    Bad filter options are scene errors naming ``object[i].options.<filter>``. ``bar``:
    an optional progress bar updated per chunk.
    """
    chunk = max(1, int(settings.chunk))
    obj = scene.objects[lk.object]
    fn = _filter_function(lk.filter, obj)
    out = np.empty((len(lk), obj.texture.channels))
    exact = _exact_ray(lk) and "ray_uv" not in lk.options
    for lo in range(0, len(lk), chunk):
        sl = slice(lo, lo + chunk)
        # The reference's exact-ray mode casts its sample rays through this scene.
        opts = {**lk.options, "ray_uv": lk.ray_uv(lo)} if exact else lk.options
        try:
            out[sl] = fn(obj.texture, lk.s[sl], lk.t[sl], lk.J[sl], sigma=scene.sigma,
                         precision=settings.precision, **opts)
        except (TypeError, ValueError, OverflowError) as e:
            if not lk.options:
                raise
            # Unknown or bad filter options are scene errors; name the key.
            name = lk.filter if isinstance(lk.filter, str) else "custom"
            raise SceneError(f"filter {name!r} rejected its options {lk.options}: {e}",
                             f"{obj.key}.options.{name}") from e
        if bar is not None:
            bar.update(min(chunk, len(lk) - lo))
    return out


def _tint(obj: ObjectSpec, c: int) -> np.ndarray:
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


def store_texels(obj: ObjectSpec, lk: Lookup, out: np.ndarray, color: np.ndarray, alpha: np.ndarray,
                 c: int) -> int:
    """Write filtered texels into the colour buffers at the lookup's rows; returns the count of bad rows.

    Rows with non-finite texels are stored as colour 0, coverage 0 (the background shows).
    """
    col, a = _to_output(out, c, getattr(lk.texture, "alpha_channel", None))
    bad = ~(np.isfinite(col).all(axis=1) & np.isfinite(a))
    col = col * _tint(obj, c)
    if bad.any():
        col = np.where(bad[:, None], 0.0, col)
        a = np.where(bad, 0.0, a)
    color[lk.index] = col
    alpha[lk.index] = a
    return int(bad.sum())


def flat_colors(scene: Scene, hits, color: np.ndarray, alpha: np.ndarray, c: int) -> None:
    """The tint of every valid hit on an object without a texture, coverage 1."""
    for obj in scene.objects:
        if obj.texture is None:
            m = np.flatnonzero((hits.obj == obj.index) & hits.valid)
            color[m] = _tint(obj, c)
            alpha[m] = 1.0


def warn_nonfinite(count: int) -> None:
    """The warning a render gives when filters returned NaN/Inf for ``count`` pixels."""
    if count:
        warnings.warn(f"filters returned non-finite values for {count} "
                      "pixels (painted background)", RuntimeWarning, stacklevel=3)


class TextureStage:
    """Filter every textured row with its object's (or the override) filter, or take the given texels."""

    name = "texture"
    order = 20.0

    def applies(self, scene: Scene) -> bool:
        return any(o.texture is not None for o in scene.objects)

    def run(self, ctx: RenderContext) -> None:
        given = ctx.texels or {}
        todo = [lk for lk in ctx.lookups if lk.object not in given]
        if ctx.origins is not None:
            for lk in todo:
                if _exact_ray(lk):
                    raise SceneError("the reference filter's exact-ray mode casts from the camera, not from "
                                     "lens points: not available with dof = \"reference\"",
                                     f"{ctx.scene.objects[lk.object].key}.options.reference.exact")
        bar = _progress(ctx, sum(len(lk) for lk in todo), "filtering")
        bad = 0
        try:
            for lk in ctx.lookups:
                out = given[lk.object] if lk.object in given else filter_lookup(ctx.scene, ctx.settings, lk, bar=bar)
                bad += store_texels(ctx.scene.objects[lk.object], lk, out, ctx.color, ctx.alpha, ctx.channels)
        finally:
            if bar is not None:
                bar.close()
        ctx.stats.filter_nonfinite += bad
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
