"""Spline-scheme bundles on disk (docs/formats.md, "Spline bundles").

Round trip, the plain MIP OpenImageIO opens, and named defects.
"""

import json
import shutil

import numpy as np
import OpenImageIO as oiio
import pytest
import scipy.ndimage as ndi

from fourtex.formats.bundle import load_bundle, read_manifest, write_bundle
from fourtex.formats.validate import FormatError
from fourtex.preprocess.pipeline import preprocess_image
from fourtex.preprocess.spectrum import dft2
from fourtex.preprocess.spline import spline_pyramid
from fourtex.sampling.filters import sample
from fourtex.sampling.texture import Texture

SOURCE = {"path": "t.exr", "sha256": "0" * 64, "colorspace": "linear", "alpha": "none", "format": "float"}


@pytest.fixture(scope="module")
def texture():
    return np.random.default_rng(7).random((24, 40, 3))


@pytest.fixture(scope="module")
def bundle_dir(tmp_path_factory, texture):
    d = tmp_path_factory.mktemp("spline")
    r = preprocess_image(texture, scheme="spline", budget=3.0)
    write_bundle(r, d / "t.ftex", source=SOURCE)
    return d / "t.ftex"


def test_round_trip_keeps_the_scheme_and_everything_the_filter_reads(bundle_dir, texture, rng):
    mem = preprocess_image(texture, scheme="spline", budget=3.0)
    b = load_bundle(bundle_dir)
    assert b.spline == mem.spline and b.params == mem.params
    assert b.sets.bins == mem.sets.bins and np.array_equal(b.sets.count, mem.sets.count)
    assert np.array_equal(b.sets.kx, mem.sets.kx) and np.array_equal(b.sets.ky, mem.sets.ky)
    assert np.max(np.abs(b.sets.coef - mem.sets.coef)) < 1e-7
    s, t = rng.uniform(-2, 2, 300), rng.uniform(-2, 2, 300)
    J = rng.normal(0, 1, (300, 2, 2)) * np.exp2(rng.uniform(-3, 6, (300, 1, 1)))
    a = sample("fourier", Texture(texture, bundle=mem), s, t, J)
    c = sample("fourier", Texture(texture, bundle=b), s, t, J)
    assert np.max(np.abs(a - c)) < 1e-6  # float32 storage
    m = read_manifest(bundle_dir)
    assert m["params"]["scheme"] == "spline" and "harshness" not in m["params"]
    assert m["memory"]["total_multiple"] <= 3.0


def test_mip_is_a_plain_pyramid_openimageio_reads(bundle_dir, texture):
    """mip.exr holds the spline's knot values; their B-spline prefilter gives the coefficients."""
    b = load_bundle(bundle_dir)
    want = spline_pyramid(dft2(texture), 40, b.spline.gammas, values=False)
    ts = oiio.TextureSystem(False)
    opt = oiio.TextureOpt()
    got = ts.texture(str(bundle_dir / "mip.exr"), opt, 0.5, 0.5, 0, 0, 0, 0, 3)
    assert np.all(np.isfinite(got)) and abs(got[0] - texture[:, :, 0].mean()) < 0.2
    for level, coef in zip(b.levels, want, strict=True):
        if min(level.shape[:2]) < 2:
            continue
        rec = np.stack([ndi.spline_filter(level[:, :, c], order=3, mode="grid-wrap") for c in range(3)], -1)
        assert np.max(np.abs(rec - coef)) < 1e-6


def _copy(src, dst):
    shutil.copytree(src, dst)
    return dst


@pytest.mark.parametrize("mutate, key", [
    (lambda m: m["spline"]["gammas"].pop(), "spline.gammas"),
    (lambda m: m["spline"].update(elongations=4), "spline.elongations"),
    (lambda m: m["spline"].update(probes=3), "spline.probes"),
    (lambda m: m["freqsets"]["bins"][3].update(offset=1), "freqsets.bins[3].offset"),
    (lambda m: m["freqsets"]["bins"][2].update(elongation=4), "freqsets.bins[2]"),
    (lambda m: m["freqsets"].update(entries=m["freqsets"]["entries"] + 1), "freqsets.entries"),
    (lambda m: m["freqsets"].update(image_size=[4, 4]), "freqsets.image_size"),
    (lambda m: m.pop("spline"), "spline"),
])
def test_manifest_defects_name_the_key(bundle_dir, tmp_path, mutate, key):
    b = _copy(bundle_dir, tmp_path / "b.ftex")
    m = json.loads((b / "manifest.json").read_text())
    mutate(m)
    (b / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(FormatError) as e:
        load_bundle(b)
    assert e.value.path == str(b / "manifest.json") and e.value.key.startswith(key), str(e.value)


@pytest.mark.parametrize("damage", ["kx out of range", "fractional kx", "padding", "nan"])
def test_freqsets_defects_are_refused(bundle_dir, tmp_path, damage):
    if damage == "padding":  # RGBA entries end in (Re_A, Im_A, 0, 0): a texel with padding
        rgba = np.random.default_rng(3).random((24, 40, 4))
        write_bundle(preprocess_image(rgba, scheme="spline", budget=3.0, alpha_channel=3), tmp_path / "b.ftex",
                     source=SOURCE)
        b = tmp_path / "b.ftex"
    else:
        b = _copy(bundle_dir, tmp_path / "b.ftex")
    inp = oiio.ImageInput.open(str(b / "freqsets.exr"))
    px = np.array(inp.read_image(0, 0, 0, 4, "float"))
    inp.close()
    if damage == "kx out of range":
        px[0, 0, 0] = 1000
    elif damage == "fractional kx":
        px[0, 0, 1] = 0.5
    elif damage == "padding":
        px[0, 2, 3] = 0.25  # entry 0's third texel, its last float
    else:
        px[0, 0, 2] = np.nan
    out = oiio.ImageOutput.create(str(b / "freqsets.exr"))
    assert out.open(str(b / "freqsets.exr"), oiio.ImageSpec(px.shape[1], px.shape[0], 4, "float"))
    out.write_image(px)
    out.close()
    with pytest.raises(FormatError) as e:
        load_bundle(b)
    assert e.value.path == str(b / "freqsets.exr")
