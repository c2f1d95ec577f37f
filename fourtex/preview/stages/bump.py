"""Stage ``bump`` (order 30) and the object keys of bump mapping: reflected radiance of objects with a normal map.

Object keys::

    normal_map = "../normals/grid_normal.png"   # image (SBM learned in memory), .sbm, or
                                                 # a .ftex bundle holding normals.sbm
    bump = "sbm" | "toksvig" | "average" | "reference"   # default "sbm"
    vectors = "auto" | k               # SBM exemplars per texel (default: auto = L + 1;
                                       # an .sbm file's own setting when it is used as is)
    bump_scale = 1.0                   # (0, 1e6]: height maps: texels of displacement per unit
                                       # height; normal maps: factor on the tangent tilt
    bump_max_samples = 262144          # reference: texels / samples per pixel cap (counted), 64..2^24
    sbm_learn_from = "continuous"      # sbm learnt in memory from the bilinear field or
                                       # "texels" (centres only; SBMParams.learn_from)
    bump_taps = 16                     # sbm: most shading taps along an elongated lobe
                                       # (1..256; 1 = isotropic lobes, the thesis's model)
    bump_reference_spacing = 0.5       # reference: sample spacing, level-0 texels [1/64, 0.5]
    bump_reference_converge = true     # reference: refine per pixel until estimates agree
                                       # (fourtex.bump.reference; false: one lattice)
    bump_reference_tolerance = 0.01    # reference: agreement wanted, linear radiance (0, 1]
    bump_reference_sample = 1024       # reference: only about this many pixels of the frame,
                                       # every s-th column and row (the rest of the object
                                       # black; compare --quick; default: every pixel)

The normal map shares the object's texture coordinates (``uv_scale`` repeats it, like
the texture). The methods are described in :mod:`fourtex.bump.shading`; the stage
leaves ``ctx.data["radiance"][object] = (pixel indices, radiance)`` for the lighting
stage, ``ctx.data["bump_stats"]`` and, for converged references,
``ctx.data["bump_reference"][object] = (pixel indices, ReferenceReport)``.
"""

from __future__ import annotations

import warnings

import numpy as np

from fourtex.bump.normalmap import load_normal_map
from fourtex.bump.reference import DEFAULT_TOLERANCE, converged_reference, reference_sample
from fourtex.bump.shading import (
    BUMP_METHODS,
    DEFAULT_TAPS,
    MAX_REFERENCE_SPACING,
    MAX_TAPS,
    REFERENCE_MAX_SAMPLES,
    REFERENCE_MIN_SAMPLES,
    REFERENCE_SPACING,
    BumpSampleCapWarning,
    BumpStats,
    shade_bump,
)
from fourtex.core.errors import FourtexError
from fourtex.core.params import LEARN_FROM, MAX_HEIGHT_SCALE, MAX_VECTORS
from fourtex.preview.context import RenderContext
from fourtex.preview.keys import SceneError, boolean, choice_parser, integer, integer_or, number
from fourtex.preview.pipeline import register_stage
from fourtex.preview.scene import register_key
from fourtex.preview.surface import hit_frames, scene_shading

__all__ = ["bump_objects", "bump_radiance", "warn_capped", "BumpStage", "BUMP_KEYS"]


def _parse_normal_map(value, key, ctx):
    p = ctx.resolve(value, key, folder_suffixes=(".ftex",))
    try:
        return load_normal_map(p)
    except FourtexError as e:
        raise SceneError(f"cannot read normal map {p}: {e.reason}", key) from None
    except (OSError, ValueError) as e:
        raise SceneError(f"cannot read normal map {p}: {e}", key) from None


#: Most reference samples per pixel a scene may ask for (each is one shading evaluation;
#: 2^24 per pixel is minutes per pixel).
MAX_REFERENCE_SAMPLES = 1 << 24
#: Finest reference sample spacing, level-0 texels: at 1/64 texel one texel of footprint
#: already takes 64^2 samples, so finer spacing only hits the sample cap (and a spacing
#: like 1e-300 made the sample count overflow).
MIN_REFERENCE_SPACING = 1.0 / 64


def bump_objects(scene) -> list:
    """Objects with a normal map."""
    return [o for o in scene.objects if "normal_map" in o.extra]


BUMP_KEYS = ("normal_map", "bump", "vectors", "bump_scale", "bump_max_samples", "bump_taps", "sbm_learn_from",
              "bump_reference_spacing", "bump_reference_converge", "bump_reference_tolerance", "bump_reference_sample")


def _check_scene(scene) -> None:
    for o in scene.objects:
        if "normal_map" not in o.extra:
            for k in BUMP_KEYS[1:]:
                if k in o.extra:
                    raise SceneError("needs normal_map on the same object", f"{o.key}.{k}")


class BumpStage:
    """Order 30: reflected radiance of every pixel of objects with a normal map."""

    name = "bump"
    order = 30.0

    def applies(self, scene) -> bool:
        # Bump keys without a normal map also bring the stage in, to report them.
        return any(k in o.extra for o in scene.objects for k in BUMP_KEYS)

    def run(self, ctx: RenderContext) -> None:
        rad, stats = bump_radiance(ctx.scene, ctx.camera, ctx.hits, ctx.origins,
                                   reports=ctx.data.setdefault("bump_reference", {}), progress=ctx.settings.progress)
        ctx.data.setdefault("radiance", {}).update(rad)
        ctx.data["bump_stats"] = stats
        warn_capped(stats)


def bump_radiance(scene, camera, hits, origins=None, reports: dict | None = None,
                  progress: bool | None = False) -> tuple[dict, BumpStats]:
    """Reflected radiance of every hit on an object with a normal map.

    Returns ``(radiance, stats)``: object index -> ``(rows of hits, radiance)`` (what
    the lighting stage multiplies in, ``ctx.data["radiance"]``) and the
    :class:`~fourtex.bump.shading.BumpStats`. ``origins (N, 3)``: per-row ray origins
    (lens rays), default the camera. ``reports``: filled with object index -> ``(rows,
    ReferenceReport)`` for objects shaded by the converged reference (with
    ``bump_reference_sample``: the sampled pixels only). ``progress``: the converged
    reference's progress bar (:func:`fourtex.bump.reference.converged_reference`).
    """
    _check_scene(scene)
    model = scene_shading(scene)
    rad = {}
    stats = BumpStats()
    for obj in bump_objects(scene):
        nm = obj.extra["normal_map"].learning(obj.extra.get("sbm_learn_from"))
        idx, frames = hit_frames(camera, hits, obj, origins)
        dst = hits.dst[idx]
        J = dst * np.array([nm.width, nm.height], np.float64)[None, :, None]
        st = hits.st[idx]
        try:
            if obj.extra.get("bump") == "reference" and obj.extra.get("bump_reference_converge", True):
                keep = reference_sample(idx, camera.width, camera.height, obj.extra.get("bump_reference_sample"))
                out, rep = converged_reference(
                    nm, model, st[keep, 0], st[keep, 1], J[keep], tuple(f[keep] for f in frames), sigma=scene.sigma,
                    pixel_angle=camera.pixel_scale, bump_scale=obj.extra.get("bump_scale", 1.0),
                    max_samples=obj.extra.get("bump_max_samples", REFERENCE_MAX_SAMPLES),
                    spacing=obj.extra.get("bump_reference_spacing", REFERENCE_SPACING),
                    tolerance=obj.extra.get("bump_reference_tolerance", DEFAULT_TOLERANCE), stats=stats,
                    progress=progress)
                full = np.zeros((idx.shape[0], out.shape[1]))
                full[keep] = out
                rad[obj.index] = (idx, full)
                if reports is not None:
                    reports[obj.index] = (idx[keep], rep)
                continue
            rad[obj.index] = (idx, shade_bump(
                nm, obj.extra.get("bump", "sbm"), model, st[:, 0], st[:, 1], J, frames,
                sigma=scene.sigma, pixel_angle=camera.pixel_scale,
                vectors=obj.extra.get("vectors"), bump_scale=obj.extra.get("bump_scale", 1.0),
                max_samples=obj.extra.get("bump_max_samples", REFERENCE_MAX_SAMPLES),
                taps=obj.extra.get("bump_taps", DEFAULT_TAPS),
                reference_spacing=obj.extra.get("bump_reference_spacing", REFERENCE_SPACING), stats=stats))
        except FourtexError as e:
            raise SceneError(e.reason, f"{obj.key}.normal_map") from None
    return rad, stats


def warn_capped(stats) -> None:
    """The warning a render gives when reference bump pixels hit their sample cap."""
    if stats.reference_capped:
        warnings.warn(f"{stats.reference_capped} reference bump pixels hit the sample cap",
                      BumpSampleCapWarning, stacklevel=3)


register_key("object", "normal_map", _parse_normal_map)
register_key("object", "bump", choice_parser(BUMP_METHODS))
register_key("object", "vectors", lambda v, key, ctx: integer_or(v, key, ("auto",), 1, MAX_VECTORS))
register_key("object", "bump_scale", lambda v, key, ctx: number(v, key, gt=0.0, le=MAX_HEIGHT_SCALE))
register_key("object", "bump_max_samples",
             lambda v, key, ctx: integer(v, key, REFERENCE_MIN_SAMPLES ** 2, MAX_REFERENCE_SAMPLES))
register_key("object", "bump_taps", lambda v, key, ctx: integer(v, key, 1, MAX_TAPS))
register_key("object", "bump_reference_spacing",
             lambda v, key, ctx: number(v, key, ge=MIN_REFERENCE_SPACING, le=MAX_REFERENCE_SPACING))
register_key("object", "sbm_learn_from", choice_parser(LEARN_FROM))
register_key("object", "bump_reference_converge", lambda v, key, ctx: boolean(v, key))
register_key("object", "bump_reference_tolerance", lambda v, key, ctx: number(v, key, gt=0.0, le=1.0))
register_key("object", "bump_reference_sample", lambda v, key, ctx: integer(v, key, 1, MAX_REFERENCE_SAMPLES))
register_stage(BumpStage())
