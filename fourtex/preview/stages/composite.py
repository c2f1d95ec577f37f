"""Stage ``composite`` (order 80, always): premultiplied surface colour over the background."""

from __future__ import annotations

import numpy as np

from fourtex.preview.pipeline import RenderContext, register_stage
from fourtex.preview.scene import Scene

__all__ = ["CompositeStage", "composite"]


def composite(color: np.ndarray, alpha: np.ndarray, background: np.ndarray) -> np.ndarray:
    """``color + (1 - alpha) * background``: premultiplied colour (N, C) over a (C,) background."""
    return color + (1.0 - alpha)[:, None] * background


class CompositeStage:
    """Premultiplied surface colour over the background; misses and invalid pixels get it."""

    name = "composite"
    order = 80.0

    def applies(self, scene: Scene) -> bool:
        return True

    def run(self, ctx: RenderContext) -> None:
        ctx.image = composite(ctx.color, ctx.alpha, ctx.background)


register_stage(CompositeStage())
