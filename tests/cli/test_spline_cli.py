"""``fourtex preprocess --scheme spline``, ``inspect`` and ``reconstruct`` on spline bundles (docs/spline.md)."""

import json

import numpy as np
import OpenImageIO as oiio
import pytest
from click.testing import CliRunner

from fourtex import load_bundle
from fourtex.cli.main import main
from fourtex.io.images import read_image, write_image


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def test_spline_bundle_end_to_end(tmp_path, rng):
    a = rng.random((61, 127, 3))
    write_image(tmp_path / "t.exr", a)
    r = run("preprocess", tmp_path / "t.exr", "-o", tmp_path / "o", "--scheme", "spline", "--gamma0", "auto",
            "--terms", "all", "--budget", "all", "-q")
    assert r.exit_code == 0, r.output
    bundle = tmp_path / "o" / "t.ftex"
    b = load_bundle(bundle)
    assert b.spline is not None and b.params.scheme == "spline" and b.params.gamma0 == "auto"
    assert b.spline.auto["gamma0"]["chosen"] == b.spline.gammas[0]
    out = run("inspect", bundle).output
    assert "scheme=spline" in out and "spline     gamma0" in out and "auto chose gamma0=" in out
    m = json.loads(run("inspect", bundle, "--json").output)
    assert m["spline"]["terms"] == "all" and m["freqsets"]["entries"] == b.sets.entries
    src = read_image(tmp_path / "t.exr").pixels
    for L in (0, 2, len(b.levels) - 1):
        r = run("reconstruct", bundle, "--level", L, "-o", tmp_path / f"r{L}.exr")
        assert r.exit_code == 0, r.output
        back = read_image(tmp_path / f"r{L}.exr").pixels
        assert np.sqrt(np.mean((back - src) ** 2)) / np.sqrt(np.mean(src ** 2)) < 1e-5, L


def test_plain_mip_of_a_spline_bundle_reads_in_openimageio(tmp_path, rng):
    write_image(tmp_path / "t.exr", rng.random((48, 80, 3)))
    assert run("preprocess", tmp_path / "t.exr", "-o", tmp_path / "o", "--scheme", "spline", "-q").exit_code == 0
    b = load_bundle(tmp_path / "o" / "t.ftex")
    ts = oiio.TextureSystem(False)
    opt = oiio.TextureOpt()
    opt.interpmode = oiio.InterpMode.Closest
    opt.mipmode = oiio.MipMode.OneLevel
    opt.swrap = opt.twrap = oiio.Wrap.Periodic
    path = str(tmp_path / "o" / "t.ftex" / "mip.exr")
    for L, lv in enumerate(b.levels[:-1]):
        h, w = lv.shape[:2]
        got = ts.texture(path, opt, 0.5 / w, 0.5 / h, 1.0 / w, 0.0, 0.0, 1.0 / h, 3)
        np.testing.assert_allclose(got, lv[0, 0], atol=1e-6, err_msg=f"level {L}")
    oiio.TextureSystem.destroy(ts)


@pytest.mark.parametrize("bad", [["--scheme", "bspline"], ["--gamma0", "9"], ["--gamma", "often"],
                                 ["--budget", "0.5"], ["--terms", "0"], ["--probes", "17"], ["--lod-shift", "-1"],
                                 ["--anisotropy", "auto"]])
def test_bad_spline_options_are_usage_errors(tmp_path, bad):
    write_image(tmp_path / "a.png", np.zeros((2, 2, 3)))
    r = CliRunner().invoke(main, ["preprocess", str(tmp_path / "a.png"), "-o", str(tmp_path / "o"), *bad])
    assert r.exit_code == 2, (bad, r.output)
    assert bad[0] in r.output and not (tmp_path / "o").exists()


def test_thesis_manifest_is_unchanged_by_the_new_options(tmp_path, rng):
    write_image(tmp_path / "t.png", rng.random((16, 16, 3)))
    assert run("preprocess", tmp_path / "t.png", "-o", tmp_path / "o", "-q").exit_code == 0
    m = json.loads((tmp_path / "o" / "t.ftex" / "manifest.json").read_text())
    assert set(m["params"]) == {"dft", "harshness", "fourier_from_level", "angles", "frequencies", "rank", "sigma"}
    assert "spline" not in m and "capacity" in m["freqsets"]


def test_spline_bundles_are_the_same_bytes_on_two_runs(tmp_path, rng):
    write_image(tmp_path / "t.png", rng.random((40, 56, 3)))
    for o in ("a", "b"):
        r = run("preprocess", tmp_path / "t.png", "-o", tmp_path / o, "--scheme", "spline", "--gamma0", "auto", "-q")
        assert r.exit_code == 0, r.output
    for f in ("manifest.json", "mip.exr", "freqsets.exr"):
        assert (tmp_path / "a/t.ftex" / f).read_bytes() == (tmp_path / "b/t.ftex" / f).read_bytes(), f
