"""Fault injection over the commands: full disks, file-size limits, read-only outputs, FIFOs and devices
as inputs, huge headers, NaN/inf/overflowing option and scene values.

Each case ends in a clear error, the right exit status (1 bad input or failed work, 2
usage error), within a time limit, and leaves no partial or temporary file. Cases that
need a process of their own (hangs, disk faults, rlimits) run the installed command in a
subprocess with a timeout; usage errors run in-process through click's test runner.
"""

import os
import resource
import struct
import subprocess
import sys
import time
import zlib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from fourtex.cli.main import main
from helpers import SAMPLES, plane_scene, tmpfs, write_raw

FOURTEX = str(Path(sys.executable).with_name("fourtex"))
BRICK = SAMPLES / "textures" / "brick.png"
#: Wall-clock limit of one faulty run (contended CI machine; a quiet one takes 1-3 s).
LIMIT = 120


def run(args, *, timeout=LIMIT, preexec_fn=None, cwd=None):
    t0 = time.monotonic()
    r = subprocess.run([FOURTEX, *map(str, args)], capture_output=True, text=True, timeout=timeout,
                       preexec_fn=preexec_fn, cwd=cwd, stdin=subprocess.DEVNULL)
    r.seconds = time.monotonic() - t0
    return r


def invoke(args):
    return CliRunner().invoke(main, [str(a) for a in args])


def leftovers(*folders):
    """Every file under the folders (temporaries included: they start with '.')."""
    out = []
    for f in folders:
        if Path(f).exists():
            out += [p for p in Path(f).rglob("*") if p.is_file()]
    return out


def _fsize_limit(nbytes):
    def apply():
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))
    return apply


# --------------------------------------------------------------------------- full disks and file-size limits


@pytest.mark.parametrize("extra", [[], ["-j", "2"]])
def test_preprocess_on_a_full_disk_fails_cleanly(tmp_path, extra):
    with tmpfs(tmp_path / "full", "300k") as full:
        r = run(["preprocess", BRICK, "-o", full, *extra])
        assert r.returncode == 1, r.stderr
        assert "brick.png" in r.stderr and ("write failed" in r.stderr or "No space" in r.stderr), r.stderr
        assert leftovers(full) == []  # no bundle, no hidden .brick.ftex.*.tmp


def test_preprocess_under_a_file_size_limit_fails_cleanly(tmp_path):
    out = tmp_path / "out"
    r = run(["preprocess", BRICK, "-o", out], preexec_fn=_fsize_limit(100 * 1024))
    assert r.returncode == 1, r.stderr
    assert "write failed" in r.stderr or "File too large" in r.stderr, r.stderr
    assert leftovers(out) == []


def test_render_png_with_20k_free_exits_1_and_leaves_nothing(tmp_path):
    with tmpfs(tmp_path / "small", "20k") as small:
        r = run(["render-preview", SAMPLES / "scenes" / "slope.toml", "-o", small / "x.png", "--size", "256x256",
                 "--filter", "trilinear"])
        assert r.returncode == 1, r.stderr
        assert "cannot write" in r.stderr and "x.png" in r.stderr
        assert leftovers(small) == []  # no truncated x.png, no temporary


def test_spectrum_on_a_full_disk_leaves_no_file(tmp_path):
    with tmpfs(tmp_path / "full", "40k") as full:
        r = run(["spectrum", BRICK, "-o", full])
        assert r.returncode == 1, r.stderr
        assert leftovers(full) == []  # no truncated spectrum_R.png, no empty G/B files


# --------------------------------------------------------------------------- inputs that are not regular files


def test_fifo_and_device_inputs_fail_fast(tmp_path):
    fifo = tmp_path / "x.png"
    os.mkfifo(fifo)
    for src in (fifo, "/dev/zero"):
        r = run(["preprocess", src, "-o", tmp_path / "o"], timeout=60)
        assert r.returncode == 1, r.stderr
        assert "not a regular file" in r.stderr and str(src) in r.stderr
    assert leftovers(tmp_path / "o") == []
    r = invoke(["spectrum", fifo, "-o", tmp_path / "s"])
    assert r.exit_code == 1 and "not a regular file (a FIFO)" in r.output


def _huge_png(path, w, h):
    """A PNG header for a w x h RGB image, 3 MB of padding (an ancillary chunk) and almost no pixel data.

    Like the issue's 2.6 MB PNG of 30000x30000 (zeros compress 1000:1): OpenImageIO opens
    it, and decoding would ask for 20 GiB of float64.
    """
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
                     + chunk(b"prVt", b"\0" * (3 << 20)) + chunk(b"IDAT", zlib.compress(b"\0" * 64))
                     + chunk(b"IEND", b""))


def test_huge_header_is_refused_before_decoding(tmp_path):
    png = tmp_path / "huge.png"
    _huge_png(png, 30000, 30000)
    r = run(["preprocess", png, "-o", tmp_path / "o"], timeout=60)
    assert r.returncode == 1 and "30000x30000" in r.stderr and "limit" in r.stderr, r.stderr
    assert r.seconds < 60
    r = invoke(["spectrum", BRICK, "-o", tmp_path / "s", "--max-pixels", "1000"])
    assert r.exit_code == 1 and "above the limit of 1,000" in r.output


def test_finite_float_overflow_is_refused_naming_the_reason(tmp_path):
    a = np.full((16, 16, 1), 3.3e38, np.float32)
    a[::2] = -3.3e38
    write_raw(tmp_path / "big.exr", a, "float")
    r = run(["preprocess", tmp_path / "big.exr", "-o", tmp_path / "o"])
    assert r.returncode == 1 and "big.exr" in r.stderr and "overflow" in r.stderr, r.stderr
    assert leftovers(tmp_path / "o") == []


# --------------------------------------------------------------------------- outputs


@pytest.mark.parametrize("args", [
    ["preprocess", BRICK, "-o", "/dev/null"],
    ["sbm", SAMPLES / "normals" / "grid_normal.png", "-o", "/dev/null"],
    ["spectrum", BRICK, "-o", "/dev/null"],
    ["approximate", BRICK, "-o", "/dev/null"],
    ["render-preview", SAMPLES / "scenes" / "slope.toml", "-o", "/dev/null/x.png"],
    ["compare", SAMPLES / "scenes" / "slope.toml", "-o", "/dev/null"],
])
def test_dev_null_output_is_one_usage_error(args):
    r = invoke(args)
    assert r.exit_code == 2 and "/dev/null" in r.output, r.output


def test_render_onto_a_device_is_refused(tmp_path):
    os.mkfifo(tmp_path / "x.png")
    r = invoke(["render-preview", SAMPLES / "scenes" / "slope.toml", "-o", tmp_path / "x.png", "--size", "4x4"])
    assert r.exit_code == 2 and "not a regular file" in r.output
    assert [p.name for p in tmp_path.iterdir()] == ["x.png"]


def test_report_that_is_a_folder_or_read_only_is_a_usage_error_before_work(tmp_path):
    (tmp_path / "rep").mkdir()
    r = invoke(["preprocess", BRICK, "-o", tmp_path / "o", "--report", tmp_path / "rep"])
    assert r.exit_code == 2 and "--report" in r.output
    assert not (tmp_path / "o").exists()  # nothing was done
    with tmpfs(tmp_path / "ro", "64k", readonly=True) as ro:
        for args in (["preprocess", BRICK, "-o", tmp_path / "o", "--report", ro / "r.json"],
                     ["sbm", SAMPLES / "normals" / "grid_normal.png", "-o", tmp_path / "o", "--report", ro / "r.json"],
                     ["preprocess", BRICK, "-o", ro / "out"],
                     ["render-preview", SAMPLES / "scenes" / "slope.toml", "-o", ro / "x.png"]):
            r = invoke(args)
            assert r.exit_code == 2 and "cannot write" in r.output and "Read-only" in r.output, r.output
    assert not (tmp_path / "o").exists()


# --------------------------------------------------------------------------- option values


@pytest.mark.parametrize("args, hint", [
    (["preprocess", BRICK, "--sigma", "nan"], "--sigma"),
    (["preprocess", BRICK, "--sigma", "inf"], "--sigma"),
    (["preprocess", BRICK, "--harshness", "nan"], "--harshness"),
    (["preprocess", BRICK, "--angles", "10000"], "--angles"),
    (["preprocess", BRICK, "--angles", "1000000"], "--angles"),
    (["preprocess", BRICK, "--vectors", "1000"], "--vectors"),
    (["preprocess", BRICK, "--frequencies", "1" + "0" * 30], "--frequencies"),
    (["preprocess", BRICK, "--fourier-from-level", "1" + "0" * 30], "--fourier-from-level"),
    (["sbm", BRICK, "--max-samples", "1" + "0" * 400], "--max-samples"),
    (["sbm", BRICK, "--height-scale", "1e400"], "--height-scale"),
    (["spectrum", BRICK, "--bin-width", "nan"], "--bin-width"),
    (["spectrum", BRICK, "--bin-width", "inf"], "--bin-width"),
    (["spectrum", BRICK, "--bin-width", "1e-12"], "--bin-width"),
    (["approximate", BRICK, "--frequencies", "1" + "0" * 40], "--frequencies"),
    (["render-preview", SAMPLES / "scenes" / "slope.toml", "--frequencies", "1" + "0" * 30], "--frequencies"),
    (["render-preview", SAMPLES / "scenes" / "slope.toml", "--size", "65536x65536"], "--size"),
    (["compare", SAMPLES / "scenes" / "slope.toml", "--runs", "1" + "0" * 20], "--runs"),
])
def test_bad_option_values_are_usage_errors_before_any_work(tmp_path, args, hint):
    out = tmp_path / ("o.png" if args[0] == "render-preview" else "o")
    r = invoke([*args, "-o", out])
    assert r.exit_code == 2, r.output
    assert hint in r.output and "Traceback" not in r.output
    assert not out.exists()


# --------------------------------------------------------------------------- scene values

@pytest.mark.parametrize("top, size, obj, key", [
    ("", (8, 8), f'normal_map = "{SAMPLES}/normals/grid_normal.png"\nbump = "reference"\n'
                 "bump_reference_spacing = 1e-300", "object[0].bump_reference_spacing"),
    ("", (8, 8), f'normal_map = "{SAMPLES}/normals/grid_normal.png"\nbump_max_samples = 1' + "0" * 400,
     "object[0].bump_max_samples"),
    ("", (8, 8), f'normal_map = "{SAMPLES}/normals/grid_normal.png"\nbump_scale = 1e300', "object[0].bump_scale"),
    ("description = " + "[" * 5000 + "]" * 5000, (8, 8), "", "<toml>"),
    ("", (65536, 65536), "", "camera.size"),
    ("sigma = 1e-300", (8, 8), "", "sigma"),
    ("", (8, 8), 'filter = "fourier"\n[object.options.fourier]\nfrequencies = 1' + "0" * 30,
     "object[0].options.fourier.frequencies"),
    ("", (8, 8), 'filter = "fourier"\n[object.options.fourier]\nbogus = 1', "object[0].options.fourier"),
    ("", (8, 8), 'filter = "fourier"\n[object.options.fourier]\nfrequencies = -5', "object[0].options.fourier"),
])
def test_bad_scene_values_exit_2_naming_file_and_key(tmp_path, top, size, obj, key):
    scene = tmp_path / "s.toml"
    scene.write_text(plane_scene(top=top, camera={"size": size}, texture=BRICK, more=obj + "\n"))
    t0 = time.monotonic()
    r = invoke(["render-preview", scene, "-o", tmp_path / "x.png", "--filter", "trilinear"]
               if "options" not in key else ["render-preview", scene, "-o", tmp_path / "x.png"])
    assert r.exit_code == 2, r.output
    assert f"{scene}: {key}" in r.output, r.output
    # one error style for every command (cli/common.py): one line, "error: <scene>: <key>: <reason>"
    assert "Traceback" not in r.output and r.output.startswith(f"error: {scene}: {key}") and \
        len(r.output.splitlines()) == 1, r.output
    assert time.monotonic() - t0 < LIMIT
    assert not (tmp_path / "x.png").exists()


def test_long_thin_environment_renders_in_seconds(tmp_path):
    env = tmp_path / "thin.exr"
    write_raw(env, np.random.default_rng(0).random((1, 100000, 3)).astype(np.float32), "float")
    scene = tmp_path / "s.toml"
    scene.write_text(plane_scene(top=f'shading = "envmap"\nenvironment = "{env}"', camera={"size": (8, 8)},
                                 texture=BRICK))
    r = run(["render-preview", scene, "-o", tmp_path / "x.exr", "--filter", "trilinear"])
    assert r.returncode == 0, r.stderr
    assert r.seconds < LIMIT
