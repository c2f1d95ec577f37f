"""What the bump and lighting stages share: the scene's shading model (its keys) and the tangent frames of hits.

Scene keys::

    shading = "envmap" | "phong"      # default "phong" when only normal maps ask for shading
    environment = "../env/sky.exr"    # envmap: lat-long radiance image (fourtex.bump.envmap)
    [light]                           # phong (defaults shown)
    direction = [0.3, 1.0, 0.5]       # towards the light, world space, non-zero
    color = 1.0                       # linear grey or [r, g, b], >= 0
    exponent = 64.0                   # Blinn-Phong exponent s, >= 0

Both stages shade with the same model (docs/design.md §10), so the keys are registered
here rather than in either stage: stages do not import each other.
"""

from __future__ import annotations

import numpy as np

from fourtex.bump.envmap import load_envmap
from fourtex.bump.shading import DEFAULT_LIGHT, SHADING_MODELS, ShadingModel
from fourtex.core.errors import FourtexError
from fourtex.io.images import read_image
from fourtex.preview.geometry import tangent_frames
from fourtex.preview.keys import MAX_RADIANCE, SceneError, choice_parser, color, number, show, vector
from fourtex.preview.scene import register_key

__all__ = ["scene_shading", "hit_frames", "MAX_EXPONENT", "MAX_RADIANCE"]

#: Largest Blinn-Phong exponent: the lobe is then narrower than 0.1 degree, below any
#: pixel's footprint of normals; larger ones only risk float overflow in the lobe width.
MAX_EXPONENT = 1e6


def _parse_environment(value, key, ctx):
    p = ctx.resolve(value, key)
    try:

        img = read_image(p)
    except FourtexError as e:
        raise SceneError(f"cannot read environment {p}: {e.reason}", key) from None
    px = img.pixels
    if not np.all(np.isfinite(px)) or np.any(px < 0):
        raise SceneError(f"environment {p} has negative or non-finite radiance", key)
    if np.any(px > MAX_RADIANCE):
        raise SceneError(f"environment {p} has radiance above {MAX_RADIANCE:g}", key)
    return p


def _parse_light(value, key, ctx):
    if not isinstance(value, dict):
        raise SceneError(f"expected a table [light], got {show(value)}", key)
    out = dict(DEFAULT_LIGHT)
    for k, v in value.items():
        kp = f"{key}.{k}"
        if k == "direction":
            d = vector(v, kp)
            # What scene_shading divides by: a length whose square underflows is no direction.
            if not np.linalg.norm(np.asarray(d)) > 0:
                raise SceneError("must be a non-zero vector", kp)
            out["direction"] = d
        elif k == "color":
            out["color"] = color(v, kp)
        elif k == "exponent":
            out["exponent"] = number(v, kp, ge=0.0, le=MAX_EXPONENT)
        else:
            raise SceneError("unknown key (expected one of: color, direction, exponent)", kp)
    return out


def scene_shading(scene) -> ShadingModel:
    """The validated shading model of a scene (raises SceneError naming the key)."""
    ex = scene.extra
    mode = ex.get("shading", "phong")
    light = dict(ex.get("light", DEFAULT_LIGHT))
    d = np.asarray(light["direction"], np.float64)
    col = np.asarray(light["color"], np.float64)
    if mode == "envmap":
        if "environment" not in ex:
            raise SceneError("shading = \"envmap\" needs an environment image", "environment")
        try:
            env = load_envmap(ex["environment"])
        except FourtexError as e:
            raise SceneError(e.reason, "environment") from None
        return ShadingModel(0, env, d / np.linalg.norm(d), col, float(light["exponent"]))
    if "environment" in ex:
        raise SceneError("only used with shading = \"envmap\"", "environment")
    return ShadingModel(1, None, d / np.linalg.norm(d), col, float(light["exponent"]))


def hit_frames(camera, hits, obj, origins=None) -> tuple[np.ndarray, tuple]:
    """Tangent frames and view vectors of ``obj``'s valid hits.

    Returns ``(idx, (T, B, N, V))``: the rows of ``hits`` on the object and their
    frames (:func:`fourtex.preview.geometry.tangent_frames`). The view vector points
    from the hit to the ray's origin: the camera, or ``origins (N, 3)`` per row (lens
    rays start on the lens).
    """
    idx = np.flatnonzero((hits.obj == obj.index) & hits.valid)
    P = hits.position[idx]
    V = (camera.position if origins is None else origins[idx]) - P
    V /= np.linalg.norm(V, axis=1, keepdims=True)
    T, B, N = tangent_frames(obj.primitive, P, hits.face[idx], V)
    return idx, (T, B, N, V)


register_key("scene", "shading", choice_parser(SHADING_MODELS))
register_key("scene", "environment", _parse_environment)
register_key("scene", "light", _parse_light)
