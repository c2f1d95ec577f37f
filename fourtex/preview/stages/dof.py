"""Stage ``dof`` (order 90) and the camera keys of depth of field: a thin lens in front of the camera.

Camera keys (docs/dof.md)::

    aperture = 0.08                # lens diameter, scene units, >= 0; absent or 0 = pinhole
                                   # (then no depth-of-field stage runs)
    focus_distance = 6.0           # view depth of the plane of focus, > 0 (required when
                                   # aperture > 0)
    dof = "layered"                # "layered" (A-buffer / b-buffers), "gather" (single-layer
                                   # baseline) or "reference" (thin-lens ray tracing)
    dof_layers = 4                 # layered: surfaces peeled per ray, 1..16
    dof_order = "depth"            # layered: accumulation order, "depth" or "thesis"
    dof_samples = 256              # reference: lens rays per pixel, 2..65536
    dof_seed = 0                   # reference: lens-sample seed, integer >= 0

The stage is the ``frame`` phase: it runs on the finished pinhole frame. ``gather``
blurs it; ``layered`` adds the deeper layers and sub-pixel fragments, shaded by the
scene's shading stages exactly as layer 0 was
(:func:`fourtex.preview.pipeline.shade_hits`), and recombines them through the
b-buffers; ``reference`` re-traces the frame through the lens and shades every lens
ray the same way. It leaves ``ctx.data["dof"]`` (method, lens, timings, the A-buffer or the reference's
convergence), which :attr:`fourtex.preview.pipeline.RenderResult.data` hands on.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from fourtex.preview.context import RenderContext
from fourtex.preview.dof.bbuffer import DEFAULT_ORDER, ORDERS, recombine
from fourtex.preview.dof.coc import Lens
from fourtex.preview.dof.gather import gather
from fourtex.preview.dof.layers import build_abuffer
from fourtex.preview.dof.lens import render_reference
from fourtex.preview.geometry import miss_hits, pack_primitives, trace_layers
from fourtex.preview.keys import MAX_COORDINATE, SceneError, choice_parser, integer, number
from fourtex.preview.pipeline import register_stage, shade_hits
from fourtex.preview.scene import Scene, register_key

__all__ = ["DofStage", "DofSettings", "dof_settings", "METHODS", "DEFAULT_LAYERS", "MAX_LAYERS",
           "DEFAULT_SAMPLES", "MAX_SAMPLES"]

METHODS = ("layered", "gather", "reference")
DEFAULT_LAYERS = 4
MAX_LAYERS = 16
DEFAULT_SAMPLES = 256
MAX_SAMPLES = 1 << 16


@dataclass(frozen=True)
class DofSettings:
    """The validated depth-of-field keys of a scene's camera."""

    aperture: float
    focus_distance: float
    method: str = "layered"
    layers: int = DEFAULT_LAYERS
    order: str = DEFAULT_ORDER
    samples: int = DEFAULT_SAMPLES
    seed: int = 0

    def lens(self, camera) -> Lens:
        return Lens.for_camera(camera, self.aperture, self.focus_distance)


def dof_settings(scene) -> DofSettings | None:
    """The scene's depth-of-field settings, None for a pinhole (SceneError naming a missing key)."""
    ex = scene.camera.extra
    a = float(ex.get("aperture", 0.0))
    if not a > 0:
        return None
    if "focus_distance" not in ex:
        raise SceneError("required when camera.aperture > 0", "camera.focus_distance")
    return DofSettings(a, float(ex["focus_distance"]), ex.get("dof", "layered"), ex.get("dof_layers", DEFAULT_LAYERS),
                       ex.get("dof_order", DEFAULT_ORDER), ex.get("dof_samples", DEFAULT_SAMPLES),
                       ex.get("dof_seed", 0))


class DofStage:
    """Order 90: the depth-of-field frame of a camera with a lens."""

    name = "dof"
    order = 90.0

    def applies(self, scene: Scene) -> bool:
        return float(scene.camera.extra.get("aperture", 0.0)) > 0.0

    def run(self, ctx: RenderContext) -> None:
        cfg = dof_settings(ctx.scene)
        cam = ctx.camera
        lens = cfg.lens(cam)
        prims = ctx.scene.primitives
        packed = pack_primitives(prims)
        info = {"method": cfg.method, "lens": lens, "settings": cfg}
        t0 = time.perf_counter()
        if cfg.method == "gather":
            depth = ctx.hits.dist
            ctx.image = gather(ctx.image, depth, lens.signed_coc(depth), cam.width, cam.height)
            info["seconds"] = {"gather": time.perf_counter() - t0}
        elif cfg.method == "layered":
            X, Y = ctx.X, ctx.Y
            centre = trace_layers(cam, prims, X, Y, layers=cfg.layers, first=ctx.hits, differentials=False,
                                  packed=packed)
            t1 = time.perf_counter()
            # What a ray that escapes every surface shows at each pixel: the background
            # through the same shading stages as the pinhole frame's misses.
            escaped = shade_hits(ctx, miss_hits(X.shape[0]), X, Y)
            ab = build_abuffer(cam, prims, lens, centre, ctx.image, escaped,
                               lambda h, x, y: shade_hits(ctx, h, x, y), packed=packed)
            t2 = time.perf_counter()
            ctx.image, binfo = recombine(ab, escaped, order=cfg.order)
            t3 = time.perf_counter()
            info.update(abuffer=ab, bbuffer=binfo,
                        seconds={"peel": t1 - t0, "abuffer": t2 - t1, "bbuffer": t3 - t2})
        else:
            ctx.image, conv = render_reference(cam, lens, prims, packed,
                                               lambda h, x, y, o: shade_hits(ctx, h, x, y, o),
                                               samples=cfg.samples, seed=cfg.seed, channels=ctx.channels,
                                               progress=ctx.settings.progress)
            info.update(convergence=conv, seconds={"reference": time.perf_counter() - t0})
        ctx.data["dof"] = info


register_key("camera", "aperture", lambda v, key, ctx: number(v, key, ge=0.0, le=MAX_COORDINATE))
register_key("camera", "focus_distance", lambda v, key, ctx: number(v, key, gt=0.0, le=MAX_COORDINATE))
register_key("camera", "dof", choice_parser(METHODS))
register_key("camera", "dof_layers", lambda v, key, ctx: integer(v, key, 1, MAX_LAYERS))
register_key("camera", "dof_order", choice_parser(ORDERS))
register_key("camera", "dof_samples", lambda v, key, ctx: integer(v, key, 2, MAX_SAMPLES))
register_key("camera", "dof_seed", lambda v, key, ctx: integer(v, key, 0, (1 << 63) - 1))
register_stage(DofStage())
