"""``fourtex shader``: the GLSL files, as shipped, into a folder (no GL context needed)."""

from click.testing import CliRunner

from fourtex.cli.main import main
from fourtex.gpu.source import LIBRARY_FILES, SHADER_FILES, layout_version, shader_source


def test_shader_command_writes_every_file(tmp_path):
    res = CliRunner().invoke(main, ["shader", "-o", str(tmp_path / "glsl")])
    assert res.exit_code == 0, res.output
    for name in SHADER_FILES:
        assert (tmp_path / "glsl" / name).read_text() == shader_source(name)
    head = (tmp_path / "glsl" / "fourtex_fourier.glsl").read_text()
    for word in ("FourtexBundle", "binding", "ftx_size", "ftx_bins", "ftx_count", "texelFetch", "REPEAT"):
        assert word in head
    assert f"bundle layout version {layout_version()}" in res.output
    assert all(n in res.output for n in LIBRARY_FILES)


def test_shader_command_unwritable_folder_is_a_usage_error(tmp_path):
    # exit 2 like every other command's unwritable -o (issue 23 #15; it was 1, "File exists")
    (tmp_path / "file").write_text("x")
    for out in (tmp_path / "file" / "sub", tmp_path / "file", "/dev/null"):
        res = CliRunner().invoke(main, ["shader", "-o", str(out)])
        assert res.exit_code == 2 and "Invalid value for '-o' / '--output'" in res.output, res.output
    assert (tmp_path / "file").read_text() == "x"
