"""End-to-end: fourtex preprocess / reconstruct / inspect on real files."""

import json

import numpy as np
import OpenImageIO as oiio
import pytest
from click.testing import CliRunner

from fourtex import load_bundle
from fourtex.cli.main import main
from fourtex.formats.storage import round_significant
from fourtex.io.images import read_image, write_image
from helpers import bad_files


def run(*args):
    r = CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)
    return r


def make_textures(folder, rng):
    folder.mkdir(parents=True, exist_ok=True)
    write_image(folder / "rgb.png", rng.random((61, 127, 3)))
    (folder / "sub").mkdir(exist_ok=True)
    write_image(folder / "sub" / "gray.tif", rng.random((20, 16, 1)), dtype="uint16")
    return folder


def test_version_and_help():
    assert run("--version").output.startswith("fourtex, version")
    for cmd in ["preprocess", "reconstruct", "inspect"]:
        r = run(cmd, "--help")
        assert r.exit_code == 0 and "Example" in r.output


def test_batch_layout_manifest_and_report(tmp_path, rng):
    src = make_textures(tmp_path / "in", rng)
    out = tmp_path / "out"
    r = run("preprocess", src, "-o", out, "--jobs", "2", "--report", tmp_path / "rep.json")
    assert r.exit_code == 0, r.output
    m = json.loads((out / "rgb.ftex" / "manifest.json").read_text())
    assert (out / "sub" / "gray.ftex" / "mip.exr").exists()
    assert m["format"] == "fourtex-bundle" and m["width"] == 127 and m["height"] == 61 and m["channels"] == 3
    assert m["source"]["colorspace"] == "srgb" and len(m["source"]["sha256"]) == 64
    assert m["params"] == {"dft": "fft", "harshness": 0.8, "fourier_from_level": 1, "angles": 4,
                           "frequencies": 64, "rank": "footprint", "sigma": 0.5}
    assert [lv["width"] for lv in m["levels"]] == [127, 63, 31, 15, 7, 3, 1]
    assert m["freqsets"]["bins"][0] == {"row": 0, "angle_sector": 0, "level": 1, "sub_level": 0, "count": 64}
    assert m["memory"]["mip_multiple"] == pytest.approx(
        sum(lv["width"] * lv["height"] for lv in m["levels"]) / (127 * 61))
    rep = json.loads((tmp_path / "rep.json").read_text())
    assert rep["summary"] == {"ok": 2, "rebuilt": 0, "skipped": 0, "failed": 0, "interrupted": 0}
    assert all(row["seconds"] > 0 and row["memory_multiple"] > 1 for row in rep["textures"])


@pytest.mark.parametrize("shape", [(1, 1, 3), (1, 7, 1), (61, 127, 3), (191, 384, 3)])
def test_sizes_round_trip_through_bundle(tmp_path, shape, rng):
    a = rng.random(shape)
    write_image(tmp_path / "t.exr", a)
    assert run("preprocess", tmp_path / "t.exr", "-o", tmp_path / "o", "-q").exit_code == 0
    b = load_bundle(tmp_path / "o" / "t.ftex")
    assert b.levels[0].shape == shape
    np.testing.assert_allclose(b.levels[0], a, atol=1e-7)  # level 0 is the source (float32)
    assert b.levels[-1].shape[:2] == (1, 1)
    np.testing.assert_allclose(b.levels[-1][0, 0], a.mean(axis=(0, 1)), atol=1e-6)


@pytest.mark.parametrize("K", [0, 1])
def test_reconstruct_all_frequencies_is_lossless(tmp_path, K, rng):
    a = rng.random((61, 127, 3))
    write_image(tmp_path / "t.exr", a)
    assert run("preprocess", tmp_path / "t.exr", "-o", tmp_path / "o", "--frequencies", "all",
               "--fourier-from-level", K, "-q").exit_code == 0
    bundle = tmp_path / "o" / "t.ftex"
    n_levels = len(load_bundle(bundle).levels)
    src = read_image(tmp_path / "t.exr").pixels
    for L in range(K, n_levels):
        out = tmp_path / f"r{L}.exr"
        r = run("reconstruct", bundle, "--level", L, "-o", out)
        assert r.exit_code == 0, r.output
        assert "rmse" in r.output
        back = read_image(out).pixels
        rel = np.sqrt(np.mean((back - src) ** 2)) / np.sqrt(np.mean(src ** 2))
        assert rel < 1e-6, (L, rel)


def test_reconstruct_with_few_frequencies_is_lossy_but_better_than_mip(tmp_path, rng):
    a = np.cumsum(np.cumsum(rng.random((64, 64, 1)) - 0.5, 0), 1)
    a = (a - a.min()) / (a.max() - a.min())
    write_image(tmp_path / "t.exr", a)
    run("preprocess", tmp_path / "t.exr", "-o", tmp_path / "o", "--frequencies", "16", "-q")
    b = load_bundle(tmp_path / "o" / "t.ftex")
    from fourtex.analysis.reconstruct import reconstruct
    from fourtex.preprocess.pyramid import level_spectrum_to_level0
    mip_only = level_spectrum_to_level0(b.levels[3], (64, 64))
    with_sets = reconstruct(b, 3)
    e0 = np.sqrt(np.mean((mip_only - a) ** 2))
    e1 = np.sqrt(np.mean((with_sets - a) ** 2))
    assert 1e-4 < e1 < e0


def test_stripes_give_same_bytes_on_two_runs(tmp_path):
    t = np.zeros((32, 48, 3))
    t[:, ::3] = 1.0
    write_image(tmp_path / "stripes.png", t)
    for o in ("a", "b"):
        assert run("preprocess", tmp_path / "stripes.png", "-o", tmp_path / o, "-q").exit_code == 0
    for f in ("manifest.json", "mip.exr", "freqsets.exr"):
        assert (tmp_path / "a/stripes.ftex" / f).read_bytes() == (tmp_path / "b/stripes.ftex" / f).read_bytes(), f


def test_16bit_and_float_inputs(tmp_path, rng):
    a = rng.random((9, 11, 3))
    write_image(tmp_path / "s16.tif", a, dtype="uint16")
    write_image(tmp_path / "f.exr", a * 1e3)
    assert run("preprocess", tmp_path / "s16.tif", tmp_path / "f.exr", "-o", tmp_path / "o", "-q").exit_code == 0
    b16 = load_bundle(tmp_path / "o" / "s16.ftex")
    bf = load_bundle(tmp_path / "o" / "f.ftex")
    assert b16.manifest["source"]["colorspace"] == "srgb" and "uint16" in b16.manifest["source"]["format"]
    assert bf.manifest["source"]["colorspace"] == "linear"
    np.testing.assert_allclose(bf.levels[0], a * 1e3, rtol=1e-6)
    np.testing.assert_allclose(b16.levels[0], read_image(tmp_path / "s16.tif").pixels, atol=1e-7)


def test_rgba_is_premultiplied_in_the_bundle(tmp_path, rng):
    a = rng.random((8, 8, 4))
    a[:, :, :3] *= a[:, :, 3:]
    write_image(tmp_path / "a.png", a)
    run("preprocess", tmp_path / "a.png", "-o", tmp_path / "o", "-q", "--storage", "float")
    b = load_bundle(tmp_path / "o" / "a.ftex")
    assert b.manifest["source"]["alpha"] == "premultiplied-by-fourtex"
    assert b.alpha_channel == 3
    np.testing.assert_allclose(b.levels[0], read_image(tmp_path / "a.png").pixels, atol=1e-7)
    assert np.all(b.levels[0][:, :, :3] <= b.levels[0][:, :, 3:] + 1e-7)
    # the default storage keeps an 8-bit sRGB source's level 0 at half precision (issue 21): exactly that
    run("preprocess", tmp_path / "a.png", "-o", tmp_path / "auto", "-q")
    b = load_bundle(tmp_path / "auto" / "a.ftex")
    assert np.array_equal(b.levels[0], round_significant(read_image(tmp_path / "a.png").pixels, 11))
    assert np.all(b.levels[0][:, :, :3] <= b.levels[0][:, :, 3:])


@pytest.mark.parametrize("kind", ["truncated", "not an image", "empty", "5 channels", "nan", "inf"])
def test_bad_input_exit_1_names_file_and_writes_no_bundle(tmp_path, kind):
    path = bad_files(tmp_path)[kind]
    r = CliRunner().invoke(main, ["preprocess", str(path), "-o", str(tmp_path / "o"), "-q"])
    assert r.exit_code == 1
    assert str(path) in r.output
    assert not (tmp_path / "o" / f"{path.stem}.ftex").exists()
    assert not [p for p in (tmp_path / "o").rglob("*")]  # nothing half-written either


def test_batch_with_one_bad_file_still_writes_the_good_ones(tmp_path, rng):
    src = make_textures(tmp_path / "in", rng)
    (src / "broken.png").write_text("not a png")
    r = CliRunner().invoke(main, ["preprocess", str(src), "-o", str(tmp_path / "o"), "--jobs", "2",
                                  "--report", str(tmp_path / "rep.json")])
    assert r.exit_code == 1
    assert "broken.png" in r.output
    assert (tmp_path / "o" / "rgb.ftex" / "manifest.json").exists()
    assert (tmp_path / "o" / "sub" / "gray.ftex" / "manifest.json").exists()
    assert not (tmp_path / "o" / "broken.ftex").exists()
    rows = {row["source"].split("/")[-1]: row for row in json.loads((tmp_path / "rep.json").read_text())["textures"]}
    assert rows["broken.png"]["status"] == "failed" and "broken.png" in rows["broken.png"]["error"]
    assert rows["rgb.png"]["status"] == "ok"


def test_incremental_skip_and_force(tmp_path, rng):
    src = make_textures(tmp_path / "in", rng)
    out = tmp_path / "o"
    rep = tmp_path / "r.json"
    run("preprocess", src, "-o", out, "-q")
    mtime = (out / "rgb.ftex" / "mip.exr").stat().st_mtime_ns
    run("preprocess", src, "-o", out, "-q", "--report", rep)
    assert {r["status"] for r in json.loads(rep.read_text())["textures"]} == {"skipped"}
    assert (out / "rgb.ftex" / "mip.exr").stat().st_mtime_ns == mtime
    # a changed parameter redoes the work, as does a changed source, as does --force
    run("preprocess", src, "-o", out, "-q", "--report", rep, "--harshness", "0.5")
    assert {r["status"] for r in json.loads(rep.read_text())["textures"]} == {"ok"}
    write_image(src / "rgb.png", rng.random((61, 127, 3)))
    run("preprocess", src, "-o", out, "-q", "--report", rep, "--harshness", "0.5")
    assert [r["status"] for r in json.loads(rep.read_text())["textures"]] == ["ok", "skipped"]
    run("preprocess", src, "-o", out, "-q", "--report", rep, "--harshness", "0.5", "--force")
    assert {r["status"] for r in json.loads(rep.read_text())["textures"]} == {"ok"}


def test_usage_errors_exit_2(tmp_path):
    assert CliRunner().invoke(main, ["preprocess", str(tmp_path / "nope"), "-o", str(tmp_path)]).exit_code == 2
    assert CliRunner().invoke(main, ["preprocess", str(tmp_path), "-o", str(tmp_path / "o")]).exit_code == 2
    write_image(tmp_path / "a.png", np.zeros((2, 2, 3)))
    for bad in (["--harshness", "0"], ["--frequencies", "zero"], ["--angles", "0"], ["--dft", "fast"]):
        r = CliRunner().invoke(main, ["preprocess", str(tmp_path / "a.png"), "-o", str(tmp_path / "o"), *bad])
        assert r.exit_code == 2, bad


def test_texture_system_samples_mip_exr_and_gets_level_values(tmp_path, rng):
    a = rng.random((48, 80, 3))
    write_image(tmp_path / "t.exr", a)
    run("preprocess", tmp_path / "t.exr", "-o", tmp_path / "o", "-q")
    b = load_bundle(tmp_path / "o" / "t.ftex")
    ts = oiio.TextureSystem(False)
    opt = oiio.TextureOpt()
    opt.interpmode = oiio.InterpMode.Closest
    opt.mipmode = oiio.MipMode.OneLevel
    opt.swrap = opt.twrap = oiio.Wrap.Periodic
    path = str(tmp_path / "o" / "t.ftex" / "mip.exr")
    for L, lv in enumerate(b.levels[:-1]):
        h, w = lv.shape[:2]
        for y, x in [(0, 0), (h - 1, w - 1), (h // 2, w // 3)]:
            s, t = (x + 0.5) / w, (y + 0.5) / h
            got = ts.texture(path, opt, s, t, 1.0 / w, 0.0, 0.0, 1.0 / h, 3)
            np.testing.assert_allclose(got, lv[y, x], atol=1e-6, err_msg=f"level {L}")
    oiio.TextureSystem.destroy(ts)


def test_inspect_summarises(tmp_path, rng):
    write_image(tmp_path / "t.png", rng.random((16, 16, 3)))
    run("preprocess", tmp_path / "t.png", "-o", tmp_path / "o", "-q")
    r = run("inspect", tmp_path / "o" / "t.ftex")
    assert r.exit_code == 0
    assert "16x16 8x8 4x4 2x2 1x1" in r.output and "memory" in r.output and "(1.332x)" in r.output
    assert json.loads(run("inspect", tmp_path / "o" / "t.ftex", "--json").output)["width"] == 16
    assert CliRunner().invoke(main, ["inspect", str(tmp_path)]).exit_code == 1


def test_normal_maps_get_an_sbm_file_and_no_colour_decoding(tmp_path, rng):
    from fourtex import load_sbm
    from fourtex.bump.normals import encode_normals

    n = rng.normal(0, 0.3, (16, 16, 3))
    n[:, :, 2] = 1.0
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    write_image(tmp_path / "wall_nrm.png", encode_normals(n), encoding="linear")
    write_image(tmp_path / "bumps.png", encode_normals(n), encoding="linear")
    r = run("preprocess", tmp_path / "wall_nrm.png", tmp_path / "bumps.png", "-o", tmp_path / "o", "-q",
            "--normal-maps", "bump*", "--vectors", "2", "--storage", "float")
    assert r.exit_code == 0, r.output
    r = run("preprocess", tmp_path / "wall_nrm.png", "-o", tmp_path / "auto", "-q")
    assert r.exit_code == 0, r.output
    codes = read_image(tmp_path / "wall_nrm.png", data=True).pixels
    # the default storage keeps 8-bit data as half-floats (issue 21): exactly the codes / 255 rounded to half
    assert np.array_equal(load_bundle(tmp_path / "auto" / "wall_nrm.ftex").levels[0], codes.astype(np.float16))
    for stem in ("wall_nrm", "bumps"):
        b = load_bundle(tmp_path / "o" / f"{stem}.ftex")
        assert b.manifest["source"]["colorspace"] == "data"
        # stored values are the raw codes / 255, not sRGB-decoded
        np.testing.assert_allclose(b.levels[0], codes, atol=1e-7)
        levels = load_sbm(b.sbm_path)
        assert levels[1].direction.shape == (8, 8, 2, 3)
        np.testing.assert_allclose(levels[1].weight.sum(axis=2), 1.0, atol=1e-6)
    assert "SBM v2 normals.sbm" in run("inspect", tmp_path / "o" / "bumps.ftex").output


def test_workers_import_the_installed_package_not_the_current_folder(tmp_path, rng):
    # Run from a folder holding a decoy fourtex/ package that imports fine but has no
    # cli (like the source checkout, whose cli/ lives beside it): worker processes must
    # still import the installed fourtex.
    import subprocess
    import sys
    from pathlib import Path

    decoy = tmp_path / "fourtex"
    decoy.mkdir()
    (decoy / "__init__.py").write_text("")
    for i in range(2):
        write_image(tmp_path / f"t{i}.png", rng.random((8, 8, 3)))
    exe = Path(sys.executable).parent / "fourtex"
    r = subprocess.run([str(exe), "preprocess", "t0.png", "t1.png", "-o", "out", "--jobs", "2", "-q"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "out" / "t1.ftex" / "manifest.json").exists()


def test_piped_run_prints_only_the_summary_line(tmp_path, rng):
    # not a terminal: no bar, but one summary line so that a CI log shows the run (issue 13); -q: nothing
    write_image(tmp_path / "a.png", rng.random((8, 8, 3)))
    r = CliRunner().invoke(main, ["preprocess", str(tmp_path / "a.png"), "-o", str(tmp_path / "o")])
    assert r.exit_code == 0
    assert r.output.startswith("preprocess: 1 ok, 0 rebuilt, 0 skipped, 0 failed in ")
    assert r.output.endswith(f" s -> {tmp_path / 'o'}\n") and r.output.count("\n") == 1
    r = CliRunner().invoke(main, ["preprocess", str(tmp_path / "a.png"), "-o", str(tmp_path / "o"), "-q"])
    assert r.exit_code == 0 and r.output == ""
