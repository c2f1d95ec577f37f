"""Issue 13's defects, each reproduced as a user met it (preprocess, sbm, inspect, reconstruct on real files)."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from fourtex.bump.normals import encode_normals
from fourtex.cli.main import main
from fourtex.io.images import write_image

FOURTEX = Path(sys.executable).parent / "fourtex"


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def normals(rng, shape=(16, 16)):
    n = rng.normal(0, 0.3, shape + (3,))
    n[:, :, 2] = 1.0
    return encode_normals(n / np.linalg.norm(n, axis=2, keepdims=True))


def report(path):
    return json.loads(Path(path).read_text())


def no_outputs(folder):
    return not Path(folder).exists() or not any(Path(folder).rglob("*"))


# ------------------------------------------------------------------ collisions

def test_collision_in_a_folder_fails_up_front_naming_both(tmp_path, rng):
    same = tmp_path / "same"
    same.mkdir()
    write_image(same / "gravel.png", rng.random((8, 8, 3)))
    write_image(same / "g.png", rng.random((8, 8, 3)))
    os.replace(same / "g.png", same / "gravel.jpg")  # PNG bytes: a JPEG would not read back exactly
    r = run("preprocess", same, "-o", tmp_path / "out")
    assert r.exit_code == 2, r.output
    assert "gravel.jpg" in r.output and "gravel.png" in r.output and "gravel.ftex" in r.output
    assert no_outputs(tmp_path / "out")


def test_collision_of_files_named_directly(tmp_path, rng):
    for d in ("a", "b"):
        (tmp_path / d).mkdir()
        write_image(tmp_path / d / "brick.png", rng.random((8, 8, 3)))
    r = run("preprocess", tmp_path / "a" / "brick.png", tmp_path / "b" / "brick.png", "-o", tmp_path / "out")
    assert r.exit_code == 2, r.output
    assert str(tmp_path / "a" / "brick.png") in r.output and str(tmp_path / "b" / "brick.png") in r.output
    assert no_outputs(tmp_path / "out")


def test_collision_by_extension_case(tmp_path, rng):
    c = tmp_path / "c"
    c.mkdir()
    write_image(c / "tex.png", rng.random((8, 8, 3)))
    write_image(c / "x.png", rng.random((8, 8, 3)))
    os.rename(c / "x.png", c / "tex.PNG")
    r = run("preprocess", c, "-o", tmp_path / "out")
    assert r.exit_code == 2, r.output
    assert "tex.png" in r.output and "tex.PNG" in r.output
    assert no_outputs(tmp_path / "out")


def test_sbm_collision_fails_up_front(tmp_path, rng):
    write_image(tmp_path / "x.png", normals(rng), encoding="linear")
    write_image(tmp_path / "x.tif", normals(rng), encoding="linear", dtype="uint8")
    r = run("sbm", tmp_path / "x.png", tmp_path / "x.tif", "-o", tmp_path / "out")
    assert r.exit_code == 2, r.output
    assert "x.png" in r.output and "x.tif" in r.output and "x.sbm" in r.output
    assert no_outputs(tmp_path / "out")


# ------------------------------------------------------------------ integrity

def _damage(bundle: Path, how: str) -> str:
    if how == "deleted":
        (bundle / "mip.exr").unlink()
        return "mip.exr"
    if how == "truncated":
        p = bundle / "mip.exr"
        p.write_bytes(p.read_bytes()[:-100])
        return "mip.exr"
    p = bundle / "freqsets.exr"  # junk of the same size: only the hash can tell
    p.write_bytes(np.random.default_rng(3).bytes(p.stat().st_size))
    return "freqsets.exr"


@pytest.mark.parametrize("how", ["deleted", "truncated", "junk"])
def test_damaged_bundle_is_rebuilt_and_inspect_fails(tmp_path, rng, how):
    write_image(tmp_path / "t.png", rng.random((24, 20, 3)))
    out = tmp_path / "out"
    assert run("preprocess", tmp_path / "t.png", "-o", out, "-q").exit_code == 0
    good = {f: (out / "t.ftex" / f).read_bytes() for f in ("mip.exr", "freqsets.exr", "manifest.json")}
    name = _damage(out / "t.ftex", how)
    r = run("inspect", out / "t.ftex")
    assert r.exit_code == 1 and name in r.output, r.output
    r = run("preprocess", tmp_path / "t.png", "-o", out, "-q", "--report", tmp_path / "r.json")
    assert r.exit_code == 0, r.output
    row = report(tmp_path / "r.json")["textures"][0]
    assert row["status"] == "rebuilt" and name in row["reason"]
    assert {f: (out / "t.ftex" / f).read_bytes() for f in good} == good  # the same bundle again
    assert run("inspect", out / "t.ftex").exit_code == 0


# ------------------------------------------------------------------ sbm batch

def test_sbm_recurses_into_folders(tmp_path, rng):
    (tmp_path / "lib" / "walls").mkdir(parents=True)
    (tmp_path / "lib" / "floors").mkdir()
    write_image(tmp_path / "lib" / "walls" / "brick_n.png", normals(rng), encoding="linear")
    write_image(tmp_path / "lib" / "floors" / "tile_n.png", normals(rng), encoding="linear")
    r = run("sbm", tmp_path / "lib", "-o", tmp_path / "out", "-q", "-j", "1")
    assert r.exit_code == 0, r.output
    assert (tmp_path / "out" / "walls" / "brick_n.sbm").is_file()
    assert (tmp_path / "out" / "floors" / "tile_n.sbm").is_file()


def test_sbm_rebuilds_when_parameters_change(tmp_path, rng):
    write_image(tmp_path / "h.png", rng.random((16, 16, 1)), dtype="uint16")
    out, rep = tmp_path / "out", tmp_path / "r.json"
    assert run("sbm", tmp_path / "h.png", "-o", out, "-q").exit_code == 0
    first = (out / "h.sbm").read_bytes()
    assert run("sbm", tmp_path / "h.png", "-o", out, "-q", "--report", rep).exit_code == 0
    assert report(rep)["textures"][0]["status"] == "skipped"
    assert run("sbm", tmp_path / "h.png", "-o", out, "-q", "--height-scale", "8", "--report", rep).exit_code == 0
    assert report(rep)["textures"][0]["status"] == "ok"
    assert (out / "h.sbm").read_bytes() != first
    assert run("sbm", tmp_path / "h.png", "-o", out, "-q", "--height-scale", "8", "--vectors", "2",
               "--report", rep).exit_code == 0
    assert report(rep)["textures"][0]["status"] == "ok"


def test_sbm_warns_about_a_photograph(tmp_path, rng):
    photo = np.clip(rng.random((32, 32, 1)) * [0.9, 0.6, 0.3] + 0.05, 0, 1)  # warm, not unit vectors
    write_image(tmp_path / "photo.png", photo)
    r = run("sbm", tmp_path / "photo.png", "-o", tmp_path / "out")
    assert r.exit_code == 0
    assert "warning" in r.output and "photo.png" in r.output and "--input normal" in r.output
    r = run("sbm", tmp_path / "photo.png", "-o", tmp_path / "out2", "--input", "normal")
    assert r.exit_code == 0 and "warning" not in r.output


# ------------------------------------------------------------------ output

SUMMARY = re.compile(r"^(preprocess|sbm): \d+ ok, \d+ rebuilt, \d+ skipped, \d+ failed in [\d.]+ s -> .+$")


@pytest.mark.parametrize("command", ["preprocess", "sbm"])
def test_piped_runs_print_one_summary_line(tmp_path, rng, command):
    write_image(tmp_path / "a_n.png", normals(rng), encoding="linear")
    write_image(tmp_path / "b_n.png", normals(rng), encoding="linear")
    p = subprocess.run([str(FOURTEX), command, str(tmp_path), "-o", str(tmp_path / "out"), "-j", "1"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert p.stdout == ""
    lines = p.stderr.splitlines()
    assert len(lines) == 1 and SUMMARY.match(lines[0]), p.stderr
    assert "2 ok" in lines[0] and str(tmp_path / "out") in lines[0]
    q = subprocess.run([str(FOURTEX), command, str(tmp_path), "-o", str(tmp_path / "out"), "-q"],
                       capture_output=True, text=True, timeout=300)
    assert q.returncode == 0 and q.stdout == q.stderr == ""


def test_corrupt_png_prints_no_library_noise(tmp_path):
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 20)
    p = subprocess.run([str(FOURTEX), "preprocess", str(bad), "-o", str(tmp_path / "out"), "-j", "1", "-q"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 1
    assert "libpng" not in p.stderr, p.stderr
    assert p.stderr.startswith(f"error: {bad}: ") and len(p.stderr.splitlines()) == 1, p.stderr


def test_reconstruct_bad_extension_is_a_usage_error_up_front(tmp_path, rng):
    write_image(tmp_path / "t.png", rng.random((8, 8, 3)))
    assert run("preprocess", tmp_path / "t.png", "-o", tmp_path / "out", "-q").exit_code == 0
    r = run("reconstruct", tmp_path / "out" / "t.ftex", "--level", "1", "-o", tmp_path / "rec" / "a.xyz")
    assert r.exit_code == 2, r.output
    assert ".xyz" in r.output and ".tmp" not in r.output
    assert not (tmp_path / "rec").exists()


@pytest.mark.parametrize("command", ["preprocess", "sbm"])
def test_report_extension_checked_before_any_work(tmp_path, rng, command):
    write_image(tmp_path / "a_n.png", normals(rng), encoding="linear")
    r = run(command, tmp_path / "a_n.png", "-o", tmp_path / "out", "--report", tmp_path / "r.txt")
    assert r.exit_code == 2, r.output
    assert ".json" in r.output
    assert no_outputs(tmp_path / "out")
