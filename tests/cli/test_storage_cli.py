"""``fourtex preprocess --storage``, ``--max-bundle-bytes`` and the size warning; ``inspect``'s bytes per part
(issue 21)."""

import json

import numpy as np
from click.testing import CliRunner

from fourtex.cli.main import main
from fourtex.io.images import write_image


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def texture(path, rng, shape=(40, 48, 3), dtype=None):
    write_image(path, rng.random(shape), dtype=dtype)
    return path


def test_storage_option_is_recorded_and_changes_the_identity(tmp_path, rng):
    src = texture(tmp_path / "a.png", rng)
    out = tmp_path / "out"
    assert run("preprocess", src, "-o", out, "-q").exit_code == 0
    m = json.loads((out / "a.ftex" / "manifest.json").read_text())
    assert m["storage"]["option"] == "auto" and m["identity"]["storage"] == "auto"
    assert m["storage"]["mip"]["type"] == "half" and m["storage"]["mip"]["level0_significant_bits"] == 11
    assert m["storage"]["mip"]["residual"]["file"] == "mip_residual" and m["format_version"] == 3
    r = run("preprocess", src, "-o", out, "--storage", "float", "--report", tmp_path / "r.json")
    assert r.exit_code == 0, r.output
    row = json.loads((tmp_path / "r.json").read_text())["textures"][0]
    assert (row["status"], row["reason"]) == ("ok", "parameters changed: compression, format_version, storage")
    m = json.loads((out / "a.ftex" / "manifest.json").read_text())
    # float storage writes what bundles before issue 21 wrote: no storage record, compression zip:1
    assert "storage" not in m and "storage" not in m["identity"] and m["identity"]["compression"] == "zip:1"
    r = run("preprocess", src, "-o", out, "--storage", "float", "--compression", "zip:1", "--report",
            tmp_path / "r.json")
    assert json.loads((tmp_path / "r.json").read_text())["textures"][0]["status"] == "skipped"


def test_inspect_shows_the_bytes_of_every_part(tmp_path, rng):
    src = texture(tmp_path / "n.png", rng)
    out = tmp_path / "out"
    assert run("preprocess", src, "-o", out, "--colorspace", "linear", "-q").exit_code == 0
    m = json.loads((out / "n.ftex" / "manifest.json").read_text())
    r = run("inspect", out / "n.ftex")
    assert r.exit_code == 0, r.output
    lines = [ln for ln in r.output.splitlines() if "B on disk" in ln]
    assert len(lines) == 2 and "storage    auto" in lines[0]
    for line, name, part in zip(lines, ("mip.exr", "freqsets.exr"), ("mip", "freqsets"), strict=True):
        assert name in line and " half " in line
        assert f"{m['integrity'][name]['size']:,} B on disk" in line
        assert f"{m['storage'][part]['bytes']:,} B in memory" in line


def test_a_large_bundle_is_announced_and_max_bundle_bytes_refuses_it(tmp_path, rng):
    big, small = texture(tmp_path / "big.png", rng, (192, 160, 3)), texture(tmp_path / "small.png", rng, (8, 8, 1))
    out, rep = tmp_path / "out", tmp_path / "r.json"
    r = run("preprocess", big, "-o", out, "--frequencies", "all", "--report", rep)
    assert r.exit_code == 0, r.output
    warning = [ln for ln in r.output.splitlines() if ln.startswith("warning:")]
    assert len(warning) == 1 and "big.png: the bundle will take about" in warning[0]
    assert "x the source's texels as float32" in warning[0] and "--frequencies all" in warning[0]
    assert json.loads(rep.read_text())["textures"][0]["warnings"] == [warning[0].removeprefix("warning: ")]
    # the defaults: ~1.8x; an 8x8 texture holds more set entries than texels (94x) but only 60 KiB
    assert "warning:" not in run("preprocess", big, small, "-o", tmp_path / "o2").output
    refused = tmp_path / "refused"
    r = run("preprocess", big, small, "-o", refused, "--frequencies", "all", "--max-bundle-bytes", "16M")
    assert r.exit_code == 1
    assert "error: " in r.output and "big.png: the bundle would take about" in r.output
    assert "above --max-bundle-bytes 16,777,216; nothing written" in r.output
    assert sorted(p.name for p in refused.iterdir()) == ["small.ftex"]  # the other texture is still done


def test_max_bundle_bytes_is_a_usage_error_when_malformed(tmp_path, rng):
    src = texture(tmp_path / "a.png", rng)
    for bad in ("0", "-5", "12Q", "lots"):
        r = run("preprocess", src, "-o", tmp_path / "o", "--max-bundle-bytes", bad)
        assert r.exit_code == 2 and "--max-bundle-bytes" in r.output, bad
    assert not (tmp_path / "o").exists()
    assert run("preprocess", src, "-o", tmp_path / "o", "--max-bundle-bytes", "2GiB", "-q").exit_code == 0


def test_half_storage_of_a_float_source_beyond_half_range_fails_that_texture(tmp_path, rng):
    hot = tmp_path / "hot.exr"
    write_image(hot, np.full((16, 16, 3), 1e5))
    r = run("preprocess", hot, "-o", tmp_path / "o", "--storage", "half")
    assert r.exit_code == 1 and "overflow half-float storage" in r.output and "hot.exr" in r.output
    assert not (tmp_path / "o" / "hot.ftex").exists()
    assert run("preprocess", hot, "-o", tmp_path / "o", "-q").exit_code == 0  # auto: a float source stays float32
