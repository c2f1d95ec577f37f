"""The shader files, their build errors, bundle upload checks, and the GL filters through the CLI and compare."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

import fourtex.analysis.machine as machine
import fourtex.gpu.context as glctx
from fourtex import FourtexError, load_bundle
from fourtex.cli.compare import compare
from fourtex.cli.main import main
from fourtex.core.constants import BUNDLE_FORMAT_VERSION
from fourtex.formats.bundle import write_bundle
from fourtex.formats.gpu_layout import LAYOUT_VERSION
from fourtex.gpu.context import GLUnavailable, ShaderBuildError, build_program, gl_context
from fourtex.gpu.source import LIBRARY_FILES, assemble, layout_version, shader_source
from fourtex.gpu.upload import DEFAULT_MAX_ROWS, check_layout, upload_bundle
from fourtex.io.images import read_image
from fourtex.preprocess.pipeline import preprocess_image
from helpers import SAMPLES, cosine_texture, gl_or_skip

SLOPE = SAMPLES / "scenes" / "slope.toml"


# --------------------------------------------------------------------------- no GL needed


def _bundle(tmp_path, **params):
    img = cosine_texture(16, 16, 3, 2, channels=3) + cosine_texture(16, 16, 7, -5, amp=0.1, channels=3)
    r = preprocess_image(img, frequencies=4, **params)
    write_bundle(r, tmp_path / "t.ftex", source={"path": "t.png", "sha256": "0", "colorspace": "linear",
                                                  "alpha": "none", "format": "float"})
    return load_bundle(tmp_path / "t.ftex")


def test_upload_refuses_a_layout_version_the_shader_does_not_know(tmp_path):
    b = _bundle(tmp_path)
    assert check_layout(b) == layout_version() == LAYOUT_VERSION
    assert b.manifest["format_version"] == 2  # float32 throughout: no residual file, format 2
    for known in (1, 2, 3):  # 1 lacks integrity records, 3 adds the residual file: the same layout
        b.manifest["format_version"] = known
        assert check_layout(b) == layout_version()
    for unknown in (BUNDLE_FORMAT_VERSION + 1, 0, "2", None):
        b.manifest["format_version"] = unknown
        with pytest.raises(FourtexError, match="layout version") as e:
            check_layout(b)
        assert "t.ftex" in str(e.value)
    b.manifest["format_version"] = BUNDLE_FORMAT_VERSION
    b.manifest["freqsets"]["texels_per_frequency"] = 3
    with pytest.raises(FourtexError, match="texels_per_frequency"):
        check_layout(b)
    b.manifest["freqsets"]["texels_per_frequency"] = 2
    b.sets.bins.reverse()
    with pytest.raises(FourtexError, match="order"):
        check_layout(b)


# --------------------------------------------------------------------------- GL


@pytest.fixture
def gl():
    return gl_or_skip()


def test_compile_errors_name_the_file_and_line(gl):
    src = shader_source("fourtex_fourier.glsl").splitlines()
    line = next(i for i, t in enumerate(src, 1) if t.startswith("const float FOURTEX_MIN_AXIS"))
    with pytest.raises(ShaderBuildError) as e:
        # A define that turns the constant's name into a number breaks that one line.
        build_program(("fullscreen.vert",), ("fourtex_fourier.glsl", "deferred_fourier.frag"),
                      defines={"FOURTEX_MIN_AXIS": "1.0"})
    msg = str(e.value)
    assert msg.startswith("GLSL compile failed (fourtex_fourier.glsl + deferred_fourier.frag)")
    assert f"fourtex_fourier.glsl:{line}:" in msg
    assert f">{line:5d} | {src[line - 1]}" in msg


def test_uniform_block_is_the_documented_std140_size(gl):
    prog = build_program(("fullscreen.vert",), ("fourtex_fourier.glsl", "deferred_fourier.frag"))
    assert prog["FourtexBundle"].size == 3 * 16 + 4 * DEFAULT_MAX_ROWS


def test_bundle_textures_hold_the_files_exactly(tmp_path, gl):
    b = _bundle(tmp_path, fourier_from_level=0)
    glb = upload_bundle(gl_context(), b)
    try:
        for L, lv in enumerate(b.levels):
            got = np.frombuffer(glb.harsh.read(level=L), np.float32).reshape(lv.shape)
            assert np.array_equal(got, lv.astype(np.float32))
        sets = read_image(b.path / "freqsets.exr", colorspace="linear").pixels.astype(np.float32)
        got = np.frombuffer(glb.sets.read(), np.float32).reshape(sets.shape)
        assert np.array_equal(got, sets)
        assert glb.levels == len(b.levels) and glb.K == 0 and glb.angles == b.params.angles
    finally:
        glb.release()


def test_render_preview_with_gl_fourier_matches_cpu_fourier(tmp_path, gl):
    runner = CliRunner()
    for f in ("gl-fourier", "fourier"):
        res = runner.invoke(main, ["render-preview", str(SLOPE), "-o", str(tmp_path / f"{f}.exr"), "--size", "24x24",
                                   "--filter", f, "--frequencies", "16", "--precision", "float32"])
        assert res.exit_code == 0, res.output
    a = read_image(tmp_path / "gl-fourier.exr", colorspace="linear").pixels
    b = read_image(tmp_path / "fourier.exr", colorspace="linear").pixels
    assert np.abs(a - b).max() <= 1e-4


def test_scene_naming_a_gl_filter_renders(tmp_path, gl):
    scene = tmp_path / "s.toml"
    scene.write_text(SLOPE.read_text().replace('"../', f'"{SAMPLES}/').replace('filter = "fourier"',
                                                                                'filter = "gl-trilinear"'))
    res = CliRunner().invoke(main, ["render-preview", str(scene), "-o", str(tmp_path / "s.png"), "--size", "16x16"])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "s.png").is_file()


@pytest.fixture
def no_context(monkeypatch):
    """Context creation fails for the test's duration; the real context comes back afterwards."""
    def refuse():
        raise GLUnavailable("no OpenGL context: egl: test says no")

    glctx.reset_context()
    monkeypatch.setattr(glctx, "_create", refuse)
    monkeypatch.setattr(machine, "_STATUS", {})
    yield
    monkeypatch.undo()
    glctx.reset_context()


def test_no_context_is_one_line_and_exit_1(tmp_path, no_context):
    res = CliRunner().invoke(main, ["render-preview", str(SLOPE), "-o", str(tmp_path / "x.png"), "--size", "8x8",
                                    "--filter", "gl-fourier"])
    assert res.exit_code == 1
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and "no OpenGL context: egl: test says no" in lines[0]
    assert not (tmp_path / "x.png").exists()


def test_compare_without_context_says_why(tmp_path, no_context):
    out = tmp_path / "out"
    res = CliRunner().invoke(compare, [str(SLOPE), "-o", str(out), "--size", "12x10", "--quick"])
    assert res.exit_code == 0, res.output
    assert not any(r["filter"].startswith("gl-") for r in json.loads((out / "results.json").read_text()))
    assert "OpenGL rows** (`gl-trilinear`, `gl-aniso`, `gl-fourier`): none, no OpenGL context: egl: test says no" \
        in (out / "results.md").read_text()


def test_compare_adds_gl_rows_and_names_the_renderer(tmp_path, gl, monkeypatch):
    monkeypatch.setattr(machine, "_STATUS", {})
    out = tmp_path / "out"
    res = CliRunner().invoke(compare, [str(SLOPE), "-o", str(out), "--size", "16x12", "--quick"])
    assert res.exit_code == 0, res.output
    data = {r["label"]: r for r in json.loads((out / "results.json").read_text())}
    assert {"gl-trilinear", "gl-aniso", "gl-fourier n=64"} <= set(data)
    for label in ("gl-trilinear", "gl-aniso", "gl-fourier n=64"):
        assert np.isfinite(data[label]["rmse"]) and data[label]["params"]["precision"] == "float32"
    # The GPU's Fourier filter is the CPU one: same error against the reference.
    assert data["gl-fourier n=64"]["rmse"] == pytest.approx(data["fourier n=64"]["rmse"], rel=1e-3)
    md = (out / "results.md").read_text()
    assert f"ran on the GL renderer `{gl.renderer}`" in md


def test_assembled_sources_number_their_parts():
    a = assemble(("fourtex_trilinear.glsl", "deferred_box.frag"), version="es300", defines={"X": 2})
    lines = a.source.splitlines()
    assert lines[:2] == ["#version 300 es", "#define X 2"]
    assert "#line 1 1" in lines and "#line 1 2" in lines
    with pytest.raises(ValueError):
        assemble(("nope.glsl",))
    with pytest.raises(ValueError):
        assemble(LIBRARY_FILES, version="330")
