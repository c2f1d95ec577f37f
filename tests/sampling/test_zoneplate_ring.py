"""Issue 20's visible artefact: the thesis scheme's jagged dark ring on the zone plate at 128².

And its absence in the spline scheme.

The cause (docs/spline.md §6): the thesis's harsh levels are brick-wall band limits, so they
ring (Gibbs); the zone plate's first dark ring sits at the texture's minimum, 0, and the
ringing pushes the Fourier filter's base below it (to -0.06), which an 8-bit sRGB image
clips to black along a band whose edge follows the coarse level's bilinear patches and the
per-pixel level blend: jagged. Terms cannot remove it (it is in the base: n = 0 has it, n =
256 too). The spline scheme's Gaussian prefilter rolls the band off smoothly.
"""

import functools

import numpy as np
import pytest

from fourtex.preprocess.pyramid import harsh_pyramid
from fourtex.preprocess.spectrum import dft2
from fourtex.preview.pipeline import trace_scene
from fourtex.preview.scene import load_scene
from fourtex.sampling.filters import sample
from helpers import SAMPLES


@functools.cache
def ring():
    """The zone plate at 128²: lookups in the annulus 8-30 texels from its centre (the first rings), and the truth."""
    lk = trace_scene(load_scene(SAMPLES / "scenes" / "zoneplate.toml", size=(128, 128))).lookups[0]
    r = np.hypot(np.mod(lk.s, 1) * 256 - 128, np.mod(lk.t, 1) * 256 - 128)
    sel = (r > 8) & (r < 30)
    s, t, J = lk.s[sel], lk.t[sel], lk.J[sel]
    return lk.texture, s, t, J, sample("reference", lk.texture, s, t, J, reconstruction="bandlimited")[:, 0]


def ring_error(name, **options):
    tex, s, t, J, ref = ring()
    out = sample(name, tex, s, t, J, **options)[:, 0]
    return float(np.sqrt(np.mean((out - ref) ** 2))), float(out.min())


def test_thesis_scheme_undershoots_into_a_dark_ring():
    ewa, _ = ring_error("ewa")
    for n in (0, 64, 256):  # the base rings: more terms do not help
        err, low = ring_error("fourier", frequencies=n)
        assert err > 3.5 * ewa and low < -0.04, n
    tex = ring()[0]
    level1 = harsh_pyramid(tex.pixels, dft2(tex.pixels))[1]
    assert tex.pixels.min() >= 0 and level1.min() < -0.04  # the cause: the harsh level itself rings


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_spline_scheme_has_no_ring(precision):
    ewa, _ = ring_error("ewa")
    err, low = ring_error("fourier", scheme="spline", precision=precision)
    assert err <= 1.1 * ewa and low > -0.005
