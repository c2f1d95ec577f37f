"""Stage ``composite`` (order 80, always): premultiplied surface colour over the background."""

from __future__ import annotations

from fourtex.preview.pipeline import RenderContext, register_stage
from fourtex.preview.scene import Scene


class CompositeStage:
    """Premultiplied surface colour over the background; misses and invalid pixels get it."""

    name = "composite"
    order = 80.0

    def applies(self, scene: Scene) -> bool:
        return True

    def run(self, ctx: RenderContext) -> None:
        ctx.image = ctx.color + (1.0 - ctx.alpha)[:, None] * ctx.background


register_stage(CompositeStage())
