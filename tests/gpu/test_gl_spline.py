"""gl-fourier on spline-scheme bundles (fourtex_spline.glsl) against the CPU filter in float32.

See docs/gpu.md, "Spline bundles".
"""

import functools

import numpy as np
import pytest

from fourtex.formats.bundle import load_bundle, write_bundle
from fourtex.preprocess.pipeline import preprocess_image
from fourtex.preview.pipeline import trace_scene
from fourtex.preview.scene import load_scene
from fourtex.sampling.filters import sample
from fourtex.sampling.filters.contract import OptionError
from fourtex.sampling.texture import Texture
from helpers import SAMPLES, gl_or_skip

SIZE = (48, 48)
SCENES = ("slope", "tiled", "zoneplate", "stripes")
SOURCE = {"path": "t", "sha256": "0" * 64, "colorspace": "linear", "alpha": "none", "format": "float"}


@pytest.fixture(autouse=True)
def _gl():
    return gl_or_skip()


@functools.cache
def _lookup(name):
    lk = trace_scene(load_scene(SAMPLES / "scenes" / f"{name}.toml", size=SIZE)).lookups[0]
    return lk.texture, lk.s, lk.t, lk.J


@pytest.mark.parametrize("n", [0, 16, None])
@pytest.mark.parametrize("zoom", [1.0, 1.0 / 16])
@pytest.mark.parametrize("scene", SCENES)
def test_gl_spline_matches_cpu_float32(scene, zoom, n):
    tex, s, t, J = _lookup(scene)
    opts = {"scheme": "spline", "frequencies": n}
    gl = sample("gl-fourier", tex, s * zoom, t * zoom, J * zoom, **opts)
    cpu = sample("fourier", tex, s * zoom, t * zoom, J * zoom, precision="float32", **opts)
    span = np.ptp(tex.pixels)
    d = gl - cpu
    assert np.sqrt(np.mean(d ** 2)) <= 1e-4 * span
    assert np.abs(d).max() <= 2e-3 * span


@pytest.mark.parametrize("shape, alpha", [((24, 40, 3), -1), ((17, 9, 1), -1), ((16, 16, 4), 3), ((12, 20, 2), 1)])
@pytest.mark.parametrize("probes", [1, 6])
def test_gl_spline_random_footprints_and_channels(shape, alpha, probes, rng):
    t = rng.random(shape)
    tex = Texture(t, bundle=preprocess_image(t, scheme="spline", budget=4.0, probes=probes, alpha_channel=alpha))
    n = 1500
    s, tt = rng.uniform(-3, 3, n), rng.uniform(-3, 3, n)
    J = rng.normal(0, 1, (n, 2, 2)) * np.exp2(rng.uniform(-5, 7, (n, 1, 1)))
    d = sample("gl-fourier", tex, s, tt, J) - sample("fourier", tex, s, tt, J, precision="float32")
    assert np.sqrt(np.mean(d ** 2)) <= 1e-4 and np.abs(d).max() <= 2e-3


@pytest.mark.parametrize("glsl", ["450", "es300"])
def test_gl_spline_reads_a_bundle_from_disk(tmp_path, rng, glsl):
    t = rng.random((32, 48, 3))
    write_bundle(preprocess_image(t, scheme="spline"), tmp_path / "t.ftex", source=SOURCE)
    tex = Texture(t, bundle=load_bundle(tmp_path / "t.ftex"))
    n = 500
    s, tt = rng.uniform(0, 1, n), rng.uniform(0, 1, n)
    J = rng.normal(0, 2, (n, 2, 2))
    d = sample("gl-fourier", tex, s, tt, J, glsl=glsl) - sample("fourier", tex, s, tt, J, precision="float32")
    assert np.abs(d).max() <= 2e-3 and np.sqrt(np.mean(d ** 2)) <= 1e-4


def test_gl_spline_invalid_rows_are_zero_and_st_entry_point_is_refused(rng):
    t = rng.random((16, 16, 3))
    tex = Texture(t, bundle=preprocess_image(t, scheme="spline"))
    s = np.array([0.1, np.nan, 0.3])
    J = np.tile(np.eye(2), (3, 1, 1))
    J[2, 0, 0] = np.inf
    out = sample("gl-fourier", tex, s, s * 0 + 0.2, J)
    assert np.all(out[1:] == 0) and np.all(np.isfinite(out))
    with pytest.raises(OptionError, match="option 'coordinates': 'st' exists for the thesis scheme's shader only"):
        sample("gl-fourier", tex, s, s, J, coordinates="st")
