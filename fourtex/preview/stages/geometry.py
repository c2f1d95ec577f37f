"""Stage ``geometry`` (order 10, always): primary rays, their hits, exact (s, t) and Jacobians, and the per-object lookups."""

from __future__ import annotations

import numpy as np

from fourtex.preview.geometry import Hits, trace
from fourtex.preview.pipeline import Lookup, RenderContext, register_stage, resolve_filter
from fourtex.preview.scene import Scene

__all__ = ["GeometryStage", "object_lookups"]


def object_lookups(scene: Scene, settings, camera, hits: Hits, X, Y) -> list[Lookup]:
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


class GeometryStage:
    """Primary rays: hits, exact (s, t) and Jacobians, per-object lookup lists."""

    name = "geometry"
    order = 10.0

    def applies(self, scene: Scene) -> bool:
        return True

    def run(self, ctx: RenderContext) -> None:
        cam = ctx.camera
        X, Y = cam.pixel_centers()
        hits = trace(cam, ctx.scene.primitives, X, Y)
        ctx.hits = hits
        inv = hits.invalid
        st = ctx.stats
        st.hits = int((hits.obj >= 0).sum())
        st.misses = st.pixels - st.hits
        st.invalid = int(inv.sum())
        st.invalid_by_object = {o.index: int((inv & (hits.obj == o.index)).sum()) for o in ctx.scene.objects}
        ctx.lookups = object_lookups(ctx.scene, ctx.settings, cam, hits, X, Y)


register_stage(GeometryStage())
