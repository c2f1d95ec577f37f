"""Stage ``geometry`` (order 10, always, phase ``trace``): primary rays, their hits, exact (s, t), Jacobians,
lookups."""

from __future__ import annotations

from fourtex.preview.context import RenderContext, object_lookups
from fourtex.preview.geometry import trace
from fourtex.preview.pipeline import register_stage
from fourtex.preview.scene import Scene

__all__ = ["GeometryStage"]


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
        ctx.hits, ctx.X, ctx.Y = hits, X, Y
        inv = hits.invalid
        st = ctx.stats
        st.hits = int((hits.obj >= 0).sum())
        st.misses = st.pixels - st.hits
        st.invalid = int(inv.sum())
        st.invalid_by_object = {o.index: int((inv & (hits.obj == o.index)).sum()) for o in ctx.scene.objects}
        ctx.lookups = object_lookups(ctx.scene, ctx.settings, cam, hits, X, Y)


register_stage(GeometryStage())
