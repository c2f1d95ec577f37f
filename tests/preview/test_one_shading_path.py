"""One shading path: a stage registered once is honoured by the render, depth of field and compare.

The walkthrough of issue 19: a maintainer adds a camera key and a stage that applies it
(here a probe, ``probe_tint``, named so that it never collides with a real stage such as an
``exposure`` one). Every consumer that turns hits into pixels must run it exactly once
per surface, so a frame with ``probe_tint = 1`` is exactly twice the plain frame (a
factor of two is exact in floating point, and every later step is linear in the
colours): under a pinhole, under each depth-of-field method, and in the frames the
texture compare suite composes from its rows' texels.
"""

import ast
import dataclasses

import numpy as np
import pytest

from fourtex.analysis.compare import RowSpec, compare_scene
from fourtex.preview.geometry import miss_hits
from fourtex.preview.keys import number
from fourtex.preview.pipeline import (
    FRAME_FIRST,
    TRACE_LAST,
    phase,
    register_stage,
    registered_stages,
    render,
    shade_hits,
    shading_stages,
    trace_scene,
    unregister_stage,
)
from fourtex.preview.scene import load_scene, loads_scene, register_key, unregister_key
from fourtex.sampling.filters import sample
from helpers import ROOT, SAMPLES

SCENES = SAMPLES / "scenes"


class ProbeTint:
    """``[camera] probe_tint = e``: radiance times ``2**e`` (the issue's walkthrough stage)."""

    name = "probe-tint"

    def __init__(self, order: float):
        self.order = order

    def applies(self, scene) -> bool:
        return "probe_tint" in scene.camera.extra

    def run(self, ctx) -> None:
        f = 2.0 ** ctx.scene.camera.extra["probe_tint"]
        if self.order < 80.0:
            ctx.color *= f  # before the composite: the surfaces only
        else:
            ctx.image = ctx.image * f  # after it: everything a ray brings back, background too


@pytest.fixture(params=[85.0, 50.0], ids=["after-composite", "before-composite"])
def exposure(request):
    register_key("camera", "probe_tint", lambda v, key, ctx: number(v, key))
    register_stage(ProbeTint(request.param))
    try:
        yield request.param
    finally:
        unregister_stage("probe-tint")
        unregister_key("camera", "probe_tint")
    assert "probe-tint" not in [s.name for s in registered_stages()]


def _camera(scene, **keys):
    return dataclasses.replace(scene, camera=dataclasses.replace(scene.camera, extra={**scene.camera.extra, **keys}))


def _pair(scene, order):
    """(plain, bright) scenes; a stage before the composite leaves the background alone, so it is black."""
    if order < 80.0:
        scene = dataclasses.replace(scene, background=(0.0,))
    return scene, _camera(scene, probe_tint=1.0)


def _assert_doubled(bright, plain):
    assert np.any(plain > 0)
    np.testing.assert_array_equal(bright, 2.0 * plain)


def test_pinhole_render(exposure):
    plain, bright = _pair(load_scene(SCENES / "dof_spheres.toml", size=(24, 24)), exposure)
    plain, bright = _camera(plain, aperture=0.0), _camera(bright, aperture=0.0)
    r = render(bright, progress=False)
    assert "probe-tint" in r.stats.stage_names and "dof" not in r.stats.stage_names
    _assert_doubled(r.image, render(plain, progress=False).image)


@pytest.mark.parametrize("keys", [{"dof": "layered", "dof_layers": 4}, {"dof": "layered", "dof_order": "thesis"},
                                  {"dof": "gather"}, {"dof": "reference", "dof_samples": 8}],
                         ids=["layered", "layered-thesis", "gather", "reference"])
@pytest.mark.parametrize("name", ["dof_spheres", "dof_fence"])
def test_depth_of_field(exposure, name, keys):
    plain, bright = _pair(load_scene(SCENES / f"{name}.toml", size=(24, 24)), exposure)
    a = render(_camera(plain, **keys), progress=False)
    b = render(_camera(bright, **keys), progress=False)
    assert "dof" in b.stats.stage_names
    if keys["dof"] == "layered":
        assert a.data["dof"]["abuffer"].stats["shaded"] > 0  # deeper layers were shaded, not only layer 0
    _assert_doubled(b.image, a.image)


def test_texture_compare_suite(exposure):
    plain, bright = _pair(load_scene(SCENES / "slope.toml"), exposure)
    kw = {"rows": [RowSpec("bilinear", "bilinear"), RowSpec("ewa", "ewa")], "runs": 1, "frames": 2,
          "size": (16, 12), "truths": {}}
    a = compare_scene(plain, **kw)
    b = compare_scene(bright, **kw)
    assert [r.label for r in a] == [r.label for r in b] == ["reference", "bilinear", "ewa"]
    for ra, rb in zip(a, b, strict=True):
        _assert_doubled(rb.image, ra.image)
        assert rb.rmse == 2.0 * ra.rmse


# --------------------------------------------------------------------------- the path itself


def test_phases_follow_the_orders():
    stages = registered_stages()
    assert [s.name for s in stages if phase(s) == "trace"] == ["geometry"]
    assert [s.name for s in stages if phase(s) == "frame"] == ["dof"]
    assert all(TRACE_LAST < s.order < FRAME_FIRST for s in stages if phase(s) == "shade")
    sc = load_scene(SCENES / "bump_grid.toml", size=(8, 8))
    assert [s.name for s in shading_stages(sc)] == ["flat", "bump", "lighting", "composite"]


@pytest.mark.parametrize("name", ["bump_grid", "dof_spheres", "cube"])
def test_shading_the_primary_hits_again_gives_the_frame(name):
    sc = _camera(load_scene(SCENES / f"{name}.toml", size=(20, 16)), aperture=0.0)
    r = render(sc, progress=False)
    ctx_like = _Ctx(r)
    X, Y = r.camera.pixel_centers()
    np.testing.assert_array_equal(shade_hits(ctx_like, r.hits, X, Y).reshape(r.image.shape), r.image)
    # A ray that meets nothing shows exactly what a background pixel shows.
    miss = shade_hits(ctx_like, miss_hits(3), X[:3], Y[:3])
    np.testing.assert_array_equal(miss, np.broadcast_to(r.background, miss.shape))


class _Ctx:
    """The parts of a render's context that :func:`shade_hits` reads, from a finished render."""

    def __init__(self, r):
        self.scene, self.camera, self.settings, self.background = r.scene, r.camera, r.settings, r.background
        self.channels = r.scene.channels
        self.stats = r.stats


def test_compose_runs_the_lighting_stage_too(tmp_path):
    # A lit scene without normal maps: the texture suite's frames must be the render's.
    sc = loads_scene(f"""
shading = "phong"
background = 0.2
[light]
direction = [0.2, 1.0, 0.6]
[camera]
position = [0.0, 1.0, 2.5]
look_at = [0.0, 0.0, 0.0]
size = [20, 14]
[[object]]
type = "sphere"
center = [0.0, 0.3, 0.0]
radius = 0.8
texture = "{SAMPLES.as_posix()}/textures/brick.png"
filter = "ewa"
""", base_dir=tmp_path)
    r = render(sc, progress=False)
    assert "lighting" in r.stats.stage_names
    (lk,) = r.lookups
    out = sample("ewa", lk.texture, lk.s, lk.t, lk.J, sigma=sc.sigma)
    np.testing.assert_array_equal(r.compose({lk.object: out}), r.image)
    np.testing.assert_array_equal(trace_scene(sc).compose({lk.object: out}), r.image)
    # An object left out is filtered as the render filters it.
    np.testing.assert_array_equal(trace_scene(sc).compose({}), r.image)
    with pytest.raises(ValueError, match=r"colors\[5\]: not a textured object"):
        r.compose({5: out})


def test_stages_do_not_import_each_other():
    stages = ROOT / "fourtex" / "preview" / "stages"
    names = {p.stem for p in stages.glob("*.py")} - {"__init__"}
    assert {"geometry", "texture", "bump", "lighting", "composite", "dof"} <= names
    for path in sorted(stages.glob("*.py")):
        if path.stem == "__init__":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            mods = ([a.name for a in node.names] if isinstance(node, ast.Import)
                    else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            for m in mods:
                assert not m.startswith("fourtex.preview.stages"), f"{path.name} imports {m}"
