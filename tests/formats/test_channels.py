"""The channel rule (issue 23 #2, docs/formats.md "Channel layouts"): any 1 to 4 channels, alpha the channel
the file marks as alpha wherever it is; bundle, loader, renderer and GPU upload agree.

Files are crafted with OpenImageIO: U,V and R,G,B,Z EXRs, channels foo,bar, 2- and
4-channel TIFFs without alpha, alpha at index 0, alpha-only. Before, 7 of 86 such files
gave unloadable bundles with exit 0, and overwrote a good bundle.
"""

import shutil

import numpy as np
import OpenImageIO as oiio
import pytest
from click.testing import CliRunner

from fourtex.batch.discover import Task
from fourtex.batch.jobs import preprocess_job
from fourtex.cli.main import main
from fourtex.core.errors import FourtexError
from fourtex.core.params import PreprocessParams
from fourtex.formats import bundle as bundle_module
from fourtex.formats.bundle import load_bundle
from fourtex.formats.integrity import verify_bundle
from fourtex.io.images import read_image, write_image
from fourtex.preview.pipeline import render
from fourtex.preview.scene import loads_scene
from fourtex.sampling.filters import sample
from fourtex.sampling.texture import Texture
from helpers import gl_or_skip, plane_scene

#: name -> (file name, channel names, the alpha index to ask the writer for, expected file alpha index)
LAYOUTS = {
    "U,V": ("uv.exr", ("U", "V"), -1, -1),
    "R,G,B,Z": ("rgbz.exr", ("R", "G", "B", "Z"), -1, -1),
    "foo,bar": ("foobar.exr", ("foo", "bar"), -1, -1),
    "A,X (alpha at 0)": ("ax.exr", ("A", "X"), 0, 0),
    "X,Y,A": ("xya.exr", ("X", "Y", "A"), 2, 2),
    "A only": ("a.exr", ("A",), 0, 0),
    "2-ch TIFF, no alpha": ("t2.tif", ("R", "G"), -1, -1),
    "4-ch TIFF, no alpha": ("t4.tif", ("R", "G", "B", "X"), -1, -1),
    "Y,A TIFF": ("ya.tif", ("Y", "A"), 1, 1),
    "R,G,B,A EXR": ("rgba.exr", ("R", "G", "B", "A"), 3, 3),
}


def _craft(path, names, alpha, rng):
    n = len(names)
    fmt = "uint16" if path.suffix == ".tif" else "float"
    spec = oiio.ImageSpec(12, 8, n, fmt)
    spec.channelnames = names
    spec.alpha_channel = alpha
    a = (0.1 + 0.8 * rng.random((8, 12, n))).astype(np.float32)
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec) and out.write_image(a)
    out.close()
    return path


@pytest.fixture(params=sorted(LAYOUTS))
def crafted(request, tmp_path, rng):
    name, names, alpha, want = LAYOUTS[request.param]
    return request.param, _craft(tmp_path / name, names, alpha, rng), len(names), want


def test_read_image_finds_alpha_by_name_and_stores_it_last(crafted):
    _, path, nch, want = crafted
    img = read_image(path)
    assert img.pixels.shape[2] == nch and img.file_alpha_channel == want
    assert img.alpha_channel == (nch - 1 if want >= 0 else -1)
    raw = read_image(path, data=True)  # as stored (no decoding, no premultiplication), same order
    inp = oiio.ImageInput.open(str(path))
    if path.suffix == ".tif":  # 16-bit codes, decoded as fourtex does (code / 65535)
        file_px = np.asarray(inp.read_image(0, 0, 0, nch, "uint16"), np.float64).reshape(raw.pixels.shape) / 65535
    else:
        file_px = inp.read_image(0, 0, 0, nch, "double").reshape(raw.pixels.shape)
    inp.close()
    order = [c for c in range(nch) if c != want] + ([want] if want >= 0 else [])
    assert np.array_equal(raw.pixels, file_px[:, :, order])


def test_bundle_loader_and_verify_agree_on_every_layout(crafted, tmp_path):
    label, path, nch, want = crafted
    r = CliRunner().invoke(main, ["preprocess", str(path), "-o", str(tmp_path / "out"), "-q"])
    assert r.exit_code == 0, (label, r.output)
    b = tmp_path / "out" / (path.stem + ".ftex")
    assert verify_bundle(b).status == "valid"
    bundle = load_bundle(b)  # unloadable before for U,V, R,G,B,Z, foo,bar, both TIFFs, A,X and X,Y,A
    img = read_image(path)
    assert (bundle.channels, bundle.alpha_channel) == (nch, img.alpha_channel)
    assert bundle.manifest["source"]["alpha_channel"] == want
    assert bundle.manifest["source"]["channel_names"] == list(img.file_channel_names)
    # level 0 is the source (fourier_from_level = 1): the loader returns the channels in read_image's order
    assert np.array_equal(bundle.levels[0], img.pixels.astype(np.float32).astype(np.float64))
    inp = oiio.ImageInput.open(str(b / "mip.exr"))
    spec = inp.spec()
    inp.close()
    assert spec.alpha_channel == bundle.alpha_channel  # OpenImageIO itself reads mip.exr's alpha as the manifest


def _render(texture, background):
    return render(loads_scene(plane_scene(top=f"background = {background}", camera={"size": (6, 6)},
                                          texture=texture, filter="trilinear"))).image


def test_the_renderer_composites_with_the_recorded_alpha(crafted, tmp_path):
    label, path, nch, want = crafted
    assert CliRunner().invoke(main, ["preprocess", str(path), "-o", str(tmp_path / "out"), "-q"]).exit_code == 0
    b = tmp_path / "out" / (path.stem + ".ftex")
    dark, light = _render(b, 0.0), _render(b, 1.0)
    assert np.all(np.isfinite(dark))
    background = np.all((dark == 0) & (light == 1), axis=2)  # pixels the plane does not cover
    textured = ~background
    assert textured.sum() >= 4, label
    if want < 0:  # opaque: the background never shows through the texture (it did: the last channel was alpha)
        assert np.array_equal(dark[textured], light[textured]), label
    else:  # alpha 0.1..0.9: the background shows through every textured pixel
        assert np.all(light[textured] > dark[textured]), label
    # the bundle renders as its source file does (same alpha, same channels)
    assert np.allclose(_render(path, 0.0), dark, atol=1e-6), label


def test_gpu_upload_agrees_with_the_cpu_on_a_layout_without_alpha(tmp_path, rng):
    gl_or_skip()
    path = _craft(tmp_path / "rgbz.exr", ("R", "G", "B", "Z"), -1, rng)
    assert CliRunner().invoke(main, ["preprocess", str(path), "-o", str(tmp_path / "out"), "-q"]).exit_code == 0
    bundle = load_bundle(tmp_path / "out" / "rgbz.ftex")
    tex = Texture(bundle.levels[0], bundle=bundle, alpha_channel=bundle.alpha_channel)
    s, t = rng.random(32), rng.random(32)
    J = np.repeat(np.diag([0.7, 0.3])[None], 32, axis=0)
    gl = sample("gl-fourier", tex, s, t, J, precision="float32")
    cpu = sample("fourier", tex, s, t, J, precision="float32")
    assert gl.shape == cpu.shape == (32, 4)
    assert np.abs(gl - cpu).max() <= 2e-3 * np.ptp(tex.pixels)


def test_a_bundle_the_loader_would_refuse_never_replaces_a_good_one(tmp_path, rng, monkeypatch):
    write_image(tmp_path / "t.png", rng.random((8, 8, 3)))
    task = Task(str(tmp_path / "t.png"), str(tmp_path / "t.ftex"))
    assert preprocess_job(task, PreprocessParams())["status"] == "ok"
    good = (tmp_path / "t.ftex" / "manifest.json").read_bytes()
    real = bundle_module.build_manifest

    def broken(result, *, source):
        m = real(result, source=source)
        m["alpha_channel"] = 0  # a layout the loader refuses (alpha not last)
        return m

    monkeypatch.setattr(bundle_module, "build_manifest", broken)
    row = preprocess_job(task, PreprocessParams(harshness=0.5))
    assert row["status"] == "failed" and "the bundle written would not load" in row["error"], row
    assert "alpha_channel" in row["error"]
    assert (tmp_path / "t.ftex" / "manifest.json").read_bytes() == good  # the old bundle is kept
    assert verify_bundle(tmp_path / "t.ftex").status == "valid"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.ftex", "t.png"]


def test_write_image_refuses_what_a_format_would_misread(tmp_path):
    uv = np.full((4, 4, 2), 0.5)
    with pytest.raises(FourtexError, match="2 channels without alpha cannot be stored as .png"):
        write_image(tmp_path / "uv.png", uv, alpha_channel=-1)
    write_image(tmp_path / "uv.exr", uv, alpha_channel=-1)
    back = read_image(tmp_path / "uv.exr")
    assert back.alpha_channel == -1 and np.array_equal(back.pixels, uv)
    write_image(tmp_path / "rgbz.tif", np.full((4, 4, 4), 0.25), alpha_channel=-1)
    assert read_image(tmp_path / "rgbz.tif").alpha_channel == -1
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_reconstruct_of_a_layout_without_alpha_keeps_it(tmp_path, rng):
    path = _craft(tmp_path / "uv.exr", ("U", "V"), -1, rng)
    assert CliRunner().invoke(main, ["preprocess", str(path), "-o", str(tmp_path / "out"), "-q"]).exit_code == 0
    b = tmp_path / "out" / "uv.ftex"
    r = CliRunner().invoke(main, ["reconstruct", str(b), "-l", "1", "-o", str(tmp_path / "r.png")])
    assert r.exit_code == 1 and "cannot be stored as .png" in r.output and not (tmp_path / "r.png").exists()
    r = CliRunner().invoke(main, ["reconstruct", str(b), "-l", "1", "-o", str(tmp_path / "r.exr")])
    assert r.exit_code == 0, r.output
    assert read_image(tmp_path / "r.exr").alpha_channel == -1
    shutil.rmtree(b)
