"""Issue 22's rough edges a new user hit: summary lines, -q, messages, report rows."""

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from fourtex import load_bundle
from fourtex.batch.discover import parse_shard
from fourtex.cli.main import main
from fourtex.core.errors import show_bytes
from fourtex.core.limits import MAX_PIXELS_ENV
from fourtex.io.images import read_image, write_image
from helpers import SAMPLES

SLOPE = SAMPLES / "scenes" / "slope.toml"
GRID = SAMPLES / "normals" / "grid_normal.png"


def invoke(*args):
    """The command as a pipe runs it: CliRunner's stdout is no terminal; stderr apart."""
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


@pytest.fixture
def small_png(tmp_path, rng):
    path = tmp_path / "small.png"
    write_image(path, rng.random((16, 24, 3)))
    return path


def test_approximate_and_spectrum_print_a_summary_line_when_piped(tmp_path, small_png):
    r = invoke("approximate", small_png, "--frequencies", "4,8", "-o", tmp_path / "ap")
    assert r.exit_code == 0, r.output
    assert r.stdout == "" and r.stderr.startswith("approximate: 24x16, 2 counts in ")
    assert r.stderr.rstrip().endswith(f"-> {tmp_path / 'ap'}") and r.stderr.count("\n") == 1
    r = invoke("spectrum", small_png, "-o", tmp_path / "sp")
    assert r.exit_code == 0, r.output
    assert r.stdout == "" and r.stderr.startswith("spectrum: 24x16, 3 channel(s), 5 files in ")
    assert r.stderr.count("\n") == 1


@pytest.mark.parametrize("command", ["approximate", "spectrum"])
def test_quiet_silences_approximate_and_spectrum(tmp_path, small_png, command):
    r = invoke(command, small_png, "-o", tmp_path / "o", "-q")
    assert r.exit_code == 0 and r.output == ""
    assert (tmp_path / "o").is_dir()


@pytest.mark.parametrize("ext", [".tif", ".png", ".exr"])
def test_render_preview_summary_line_quiet_and_every_listed_extension(tmp_path, ext):
    out = tmp_path / f"x{ext}"
    r = invoke("render-preview", SLOPE, "-o", out, "--size", "12x8", "--filter", "trilinear")
    assert r.exit_code == 0, r.output
    assert r.stdout == "" and r.stderr.startswith("render-preview: 12x8 trilinear in ")
    assert r.stderr.rstrip().endswith(f"-> {out}")
    assert read_image(out).pixels.shape[:2] == (8, 12)
    out.unlink()
    r = invoke("render-preview", SLOPE, "-o", out, "--size", "12x8", "--filter", "trilinear", "-q")
    assert r.exit_code == 0 and r.output == "" and out.is_file()


def test_render_preview_help_lists_every_format_it_writes():
    from fourtex.cli.common import IMAGE_OUTPUT_EXTENSIONS

    text = " ".join(invoke("render-preview", "--help").output.split())
    for ext in IMAGE_OUTPUT_EXTENSIONS:
        assert ext in text, ext
    assert "-q, --quiet" in text


def test_shard_with_count_zero_says_what_is_wrong():
    with pytest.raises(ValueError, match=r"the shard count N in I/N must be at least 1, got '1/0'"):
        parse_shard("1/0")
    r = invoke("preprocess", SAMPLES / "textures" / "brick.png", "-o", "/nonexistent/o", "--shard", "1/0")
    assert r.exit_code == 2 and "must be at least 1" in r.output and "1..0" not in r.output


@pytest.mark.parametrize("n, text", [(0, "0 B"), (1023, "1,023 B"), (1024, "1.0 KiB"), (1536, "1.5 KiB"),
                                     (65536 * 3 * 8, "1.5 MiB"), (3 * 2**30, "3.0 GiB"), (2**60, "1,024.0 PiB")])
def test_show_bytes_never_reads_zero_of_a_big_unit(n, text):
    assert show_bytes(n) == text


def test_max_pixels_message_names_a_size_that_is_not_zero(tmp_path, monkeypatch):
    monkeypatch.setenv(MAX_PIXELS_ENV, str(10**9))  # --max-pixels sets it for the workers: restored after
    r = invoke("preprocess", SAMPLES / "textures" / "brick.png", "-o", tmp_path / "o", "--max-pixels", "10")
    assert r.exit_code == 1
    assert "float64 texels alone would take 1.5 MiB" in r.stderr and "0.0 GiB" not in r.stderr


def test_frequencies_all_limit_is_a_plain_message(tmp_path, rng):
    src = tmp_path / "big.png"
    write_image(src, rng.random((1024, 1024, 3)))
    r = invoke("preprocess", src, "-o", tmp_path / "o", "--frequencies", "all", "--report", tmp_path / "r.json")
    assert r.exit_code == 1
    error = json.loads((tmp_path / "r.json").read_text())["textures"][0]["error"]
    assert error.startswith(f"{src}: storing 525,313 frequencies in each of 260 bins"), error
    assert "ValueError" not in r.stderr and "ValueError" not in error


def test_inspect_says_texel_in_the_singular(tmp_path, rng):
    write_image(tmp_path / "g.exr", rng.random((8, 8, 1)))
    assert invoke("preprocess", tmp_path / "g.exr", "-o", tmp_path / "o", "-q").exit_code == 0
    r = invoke("inspect", tmp_path / "o" / "g.ftex")
    assert r.exit_code == 0, r.output
    assert "(1 texel each)" in r.stdout and "1 texels" not in r.stdout


def test_sbm_report_rows_have_timings_per_stage(tmp_path):
    r = invoke("sbm", GRID, "-o", tmp_path / "s", "--vectors", "2", "--report", tmp_path / "r.json")
    assert r.exit_code == 0, r.output
    row = json.loads((tmp_path / "r.json").read_text())["textures"][0]
    assert set(row["timings"]) == {"read", "learn", "write"}
    assert all(v > 0 for v in row["timings"].values())
    assert sum(row["timings"].values()) <= row["seconds"]


def frames(rng, n, shape=(12, 10, 3)):
    from PIL import Image

    return [Image.fromarray((rng.random(shape) * 255).astype(np.uint8)) for _ in range(n)]


def test_several_subimages_warn_naming_the_file_and_the_count(tmp_path, rng, monkeypatch):
    src = tmp_path / "in"
    src.mkdir()
    f = frames(rng, 5)
    f[0].save(src / "anim.gif", save_all=True, append_images=f[1:], duration=50)
    f[0].save(src / "pages.tif", save_all=True, append_images=f[1:3])
    f[0].save(src / "one.gif")
    r = invoke("preprocess", src, "-o", tmp_path / "o", "--report", tmp_path / "r.json")
    assert r.exit_code == 0, r.output
    rows = {row["source"]: row for row in json.loads((tmp_path / "r.json").read_text())["textures"]}
    assert rows[str(src / "anim.gif")]["warnings"] == [
        f"{src / 'anim.gif'}: 5 subimages (frames, pages or parts); only the first is read"]
    assert rows[str(src / "pages.tif")]["warnings"] == [
        f"{src / 'pages.tif'}: 3 subimages (frames, pages or parts); only the first is read"]
    assert rows[str(src / "one.gif")]["warnings"] == []
    assert r.stderr.count("subimages (frames") == 2
    first = np.asarray(f[0], dtype=np.float64) / 255  # the first frame is what was read
    from fourtex.io.colour import srgb_to_linear
    level0 = load_bundle(tmp_path / "o" / "anim.ftex").levels[0]
    np.testing.assert_allclose(level0[..., :3], srgb_to_linear(first), atol=1e-3)  # GIF reads as RGBA
    assert np.all(level0[..., 3] == 1.0)
    import fourtex.io.images as images

    monkeypatch.setattr(images, "MAX_SUBIMAGES_COUNTED", 3)
    with pytest.warns(UserWarning, match=r"anim\.gif: more than 3 subimages"):
        read_image(src / "anim.gif")


def test_summary_and_report_count_what_the_folders_held_besides_images(tmp_path, rng):
    src = tmp_path / "in"
    (src / ".git").mkdir(parents=True)
    write_image(src / "a.png", rng.random((8, 8, 3)))
    for name in ("notes.txt", "b.tx", ".DS_Store"):
        (src / name).write_text("x")
    r = invoke("preprocess", src, "-o", tmp_path / "o", "--report", tmp_path / "r.json")
    assert r.exit_code == 0, r.output
    assert r.stderr.rstrip().endswith("; ignored in the input folders: 2 hidden, 2 not an image extension")
    ignored = json.loads((tmp_path / "r.json").read_text())["ignored"]
    assert sorted((Path(x["path"]).name, x["reason"]) for x in ignored) == [
        (".DS_Store", "hidden"), (".git", "hidden"), ("b.tx", "not an image extension"),
        ("notes.txt", "not an image extension")]
    only_text = tmp_path / "text"
    only_text.mkdir()
    (only_text / "readme.md").write_text("x")
    r = invoke("preprocess", only_text, "-o", tmp_path / "o2")
    assert r.exit_code == 2 and "no images found in" in r.output and "(ignored: 1 not an image extension)" in r.output


def test_inspect_reads_sbm_files_and_puts_the_check_in_its_json(tmp_path):
    out = tmp_path / "s"
    assert invoke("sbm", GRID, "-o", out, "--vectors", "2", "-q").exit_code == 0
    sbm = out / "grid_normal.sbm"
    r = invoke("inspect", sbm)
    assert r.exit_code == 0, r.output
    assert r.stdout.startswith(f"{sbm}: fourtex-sbm v2") and "levels     256x256:k=1 128x128:k=2 64x64:k=2" in r.stdout
    assert "integrity  intact" in r.stdout and "is a file" not in r.output
    doc = json.loads(invoke("inspect", sbm, "--json").stdout)
    assert doc["check"] == {"status": "valid", "problems": [], "unverified": None}
    assert doc["format"] == "fourtex-sbm" and [lv["k"] for lv in doc["levels"][:2]] == [1, 2]
    data = bytearray(sbm.read_bytes())
    data[-5] ^= 0xFF  # one array byte: the arrays' SHA-256 no longer matches
    sbm.write_bytes(bytes(data))
    r = invoke("inspect", sbm)
    assert r.exit_code == 1 and "integrity  DAMAGED" in r.stdout and "damaged SBM file" in r.stderr
    assert "fourtex sbm again" in r.stderr
    r = invoke("inspect", sbm, "--json")
    doc = json.loads(r.stdout)
    assert r.exit_code == 1 and doc["check"]["status"] == "damaged" and doc["check"]["problems"]


def test_inspect_json_of_a_bundle_carries_its_check_and_refuses_other_files(tmp_path, small_png):
    assert invoke("preprocess", small_png, "-o", tmp_path / "o", "-q").exit_code == 0
    bundle = tmp_path / "o" / "small.ftex"
    doc = json.loads(invoke("inspect", bundle, "--json").stdout)
    assert doc["check"] == {"status": "valid", "problems": [], "unverified": None}
    assert doc["format"] == "fourtex-bundle"
    (bundle / "mip.exr").write_bytes((bundle / "mip.exr").read_bytes()[:-3])
    r = invoke("inspect", bundle, "--json")
    assert r.exit_code == 1 and json.loads(r.stdout)["check"]["status"] == "damaged"
    r = invoke("inspect", small_png)
    assert r.exit_code == 2 and "is a file: give a bundle folder (*.ftex) or an SBM file (*.sbm)" in r.output
