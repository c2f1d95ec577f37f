"""Stage ``lighting`` (order 40): surface colour times reflected radiance.

The stage runs when the scene sets ``shading`` or has a normal map (the keys:
:mod:`fourtex.preview.surface`). Objects with a normal map take the radiance the bump
stage left in ``ctx.data["radiance"]``; the others reflect about their geometric normal.
"""

from __future__ import annotations

import numpy as np

from fourtex.bump.normalmap import flat_normal_map
from fourtex.bump.shading import radiance_to_channels, shade_bump
from fourtex.preview.context import RenderContext
from fourtex.preview.pipeline import register_stage
from fourtex.preview.scene import Scene
from fourtex.preview.surface import hit_frames, scene_shading

__all__ = ["scene_shading", "apply_lighting", "LightingStage"]


def apply_lighting(scene: Scene, camera, hits, color: np.ndarray, channels: int, radiance: dict,
                   origins=None) -> None:
    """Multiply the surface colour of every hit by its reflected radiance.

    ``color (N, channels)`` is indexed like ``hits``; ``radiance``: object index ->
    ``(rows, radiance)`` from the bump stage (``ctx.data["radiance"]``); the other
    objects reflect about their geometric normal. ``origins (N, 3)``: per-row ray
    origins (lens rays), default the camera.
    """
    model = scene_shading(scene)
    for obj in scene.objects:
        if obj.index in radiance:
            idx, L = radiance[obj.index]
        else:
            idx, frames = hit_frames(camera, hits, obj, origins)
            flat_J = np.zeros((idx.shape[0], 2, 2))  # one normal: no footprint to average over
            L = shade_bump(flat_normal_map(), "average", model, np.zeros(idx.shape[0]), np.zeros(idx.shape[0]),
                           flat_J, frames, sigma=scene.sigma, pixel_angle=camera.pixel_scale)
        color[idx] *= radiance_to_channels(L, channels)


class LightingStage:
    """Order 40: surface colour times reflected radiance (geometric normal without a normal map)."""

    name = "lighting"
    order = 40.0

    def applies(self, scene: Scene) -> bool:
        return "shading" in scene.extra or any("normal_map" in o.extra for o in scene.objects)

    def run(self, ctx: RenderContext) -> None:
        apply_lighting(ctx.scene, ctx.camera, ctx.hits, ctx.color, ctx.channels, ctx.data.get("radiance", {}),
                       ctx.origins)


register_stage(LightingStage())
