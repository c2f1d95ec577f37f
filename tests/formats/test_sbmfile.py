import json
import struct
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
from click.testing import CliRunner

from fourtex.batch.jobs import sbm_job
from fourtex.bump.normals import encode_normals, height_to_normals
from fourtex.bump.sbm import sbm_pyramid
from fourtex.cli.sbm import sbm as sbm_command
from fourtex.core.errors import FourtexError
from fourtex.formats.sbmfile import MAGIC, SBMLevel, load_sbm, read_sbm_header, write_sbm, write_sbm_text


def independent_read(path):
    """An SBM reader written from the documented layout using only numpy, json and struct."""
    raw = Path(path).read_bytes()
    assert raw[:8] == b"\x89FTXSBM\n"
    (n,) = struct.unpack("<I", raw[8:12])
    assert (12 + n) % 64 == 0
    header = json.loads(raw[12:12 + n].decode("utf-8"))
    assert raw[12:12 + n].decode("utf-8").endswith(" ") or (12 + len(json.dumps(header))) % 64 == 0
    levels = []
    end = 12 + n
    for entry in header["levels"]:
        arrays = {}
        for name in ("direction", "weight", "spread", "covariance"):
            a = entry["arrays"][name]
            assert a["offset"] % 64 == 0 and a["offset"] >= end and a["dtype"] == "<f4"
            assert set(raw[end:a["offset"]]) <= {0}  # zero padding between arrays
            arrays[name] = np.frombuffer(raw, dtype=np.dtype(a["dtype"]), count=int(np.prod(a["shape"])),
                                         offset=a["offset"]).reshape(a["shape"])
            assert a["nbytes"] == arrays[name].nbytes
            end = a["offset"] + a["nbytes"]
        k, h, w = entry["k"], entry["height"], entry["width"]
        assert arrays["direction"].shape == (h, w, k, 3) and arrays["weight"].shape == (h, w, k)
        assert arrays["covariance"].shape == (h, w, k, 3)
        levels.append((entry["level"], arrays))
    assert end == len(raw)
    return header, levels


def parse_text(path):
    rows = {}
    comments = []
    for line in Path(path).read_text(encoding="utf-8").splitlines(keepends=True):
        if line.startswith("#"):
            comments.append(line)
            continue
        f = line.split()
        assert len(f) == 12
        rows[tuple(int(x) for x in f[:4])] = np.array([float(x) for x in f[4:]], dtype=np.float32)
    return comments, rows


def write_png(path, arr, dtype="uint8"):
    h, w, c = arr.shape
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), oiio.ImageSpec(w, h, c, dtype))
    assert out.write_image(np.ascontiguousarray(arr))
    out.close()


def normal_png(path, rng, shape=(24, 20)):
    v = rng.normal(size=shape + (3,))
    v[..., 2] = np.abs(v[..., 2]) + 0.5
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    write_png(path, np.rint(encode_normals(v) * 255).astype(np.uint8))
    return path


@pytest.fixture
def result(rng):
    v = rng.normal(size=(13, 21, 3))
    return sbm_pyramid(v / np.linalg.norm(v, axis=-1, keepdims=True), seed=4)


META = {"source": {"name": "x.png", "sha256": "ab" * 32}, "params": {"vectors": "auto", "seed": 4}}


# ----------------------------------------------------------------- binary layout

def test_layout_loads_with_numpy_alone_and_matches(tmp_path, result):
    p = tmp_path / "a.sbm"
    write_sbm(p, result.levels, META)
    header, levels = independent_read(p)
    assert header["format"] == "fourtex-sbm" and header["version"] == 2 and header["byte_order"] == "little"
    assert header["width"] == 21 and header["height"] == 13
    assert header["source"]["sha256"] == "ab" * 32 and header["params"]["seed"] == 4
    assert [e["k"] for e in header["levels"]] == [lv.k for lv in result.levels]
    assert [(e["width"], e["height"]) for e in header["levels"]] == [(lv.width, lv.height) for lv in result.levels]
    loaded = load_sbm(p)
    assert len(loaded) == len(levels) == len(result.levels)
    for (lvl, arrays), mine, ref in zip(levels, loaded, result.levels, strict=True):
        assert lvl == mine.level == ref.level
        for name in ("direction", "weight", "spread", "covariance"):
            assert arrays[name].tobytes() == getattr(mine, name).tobytes() == getattr(ref, name).tobytes()
            assert getattr(mine, name).dtype == np.float32
    assert read_sbm_header(p) == header


def test_text_export_matches_binary(tmp_path, result):
    p, t = tmp_path / "a.sbm", tmp_path / "a.sbm.txt"
    write_sbm(p, result.levels, META)
    write_sbm_text(t, result.levels, META)
    comments, rows = parse_text(t)
    assert any("ab" * 32 in c for c in comments)
    _, levels = independent_read(p)
    expect = {}
    for lvl, a in levels:
        for y, x, j in zip(*np.nonzero(a["weight"] > 0), strict=True):
            expect[(lvl, int(x), int(y), int(j))] = np.array(
                [*a["direction"][y, x, j], a["weight"][y, x, j], a["spread"][y, x, j], *a["covariance"][y, x, j]],
                dtype=np.float32)
    assert rows.keys() == expect.keys()
    for key, val in expect.items():
        assert rows[key].tobytes() == val.tobytes(), key  # bit-exact through '%.9g'


def test_version_1_files_load_with_isotropic_lobes(tmp_path, result):
    """A version-1 file (no covariance array, as fourtex wrote before anisotropic lobes)
    still loads: same arrays, ``covariance = None``; shading then treats lobes as isotropic."""
    levels = [SBMLevel(lv.level, lv.direction, lv.weight, lv.spread) for lv in result.levels]
    p = tmp_path / "v1.sbm"
    import fourtex.formats.sbmfile as F

    names, version = F.ARRAY_NAMES, F.VERSION
    try:
        F.ARRAY_NAMES, F.VERSION = names[:3], 1
        write_sbm(p, levels, META)
    finally:
        F.ARRAY_NAMES, F.VERSION = names, version
    header = read_sbm_header(p)
    assert header["version"] == 1 and "covariance" not in header["levels"][1]["arrays"]
    loaded = load_sbm(p)
    for mine, ref in zip(loaded, result.levels, strict=True):
        assert mine.covariance is None
        for name in ("direction", "weight", "spread"):
            assert getattr(mine, name).tobytes() == getattr(ref, name).tobytes()


def test_same_bytes_on_two_runs(tmp_path, rng):
    src = normal_png(tmp_path / "n_normal.png", rng)
    a, b = sbm_job(src, tmp_path / "a.sbm", {"text": True}), sbm_job(src, tmp_path / "b.sbm", {"text": True})
    assert a["status"] == b["status"] == "ok"
    assert (tmp_path / "a.sbm").read_bytes() == (tmp_path / "b.sbm").read_bytes()
    assert (tmp_path / "a.sbm.txt").read_bytes() == (tmp_path / "b.sbm.txt").read_bytes()


@pytest.mark.parametrize("damage", ["magic", "truncated", "version", "header"])
def test_load_rejects_damaged_files(tmp_path, result, damage):
    p = tmp_path / "a.sbm"
    write_sbm(p, result.levels, META)
    raw = bytearray(p.read_bytes())
    if damage == "magic":
        raw[1] = ord("X")
    elif damage == "truncated":
        raw = raw[: len(raw) - 10]
    elif damage == "version":
        raw = raw.replace(b'"version":2', b'"version":9')
    else:
        raw[12] = ord("x")  # the JSON no longer parses
    p.write_bytes(bytes(raw))
    with pytest.raises(FourtexError) as e:
        load_sbm(p)
    assert e.value.path == str(p)


def test_sbmlevel_checks_shapes():
    with pytest.raises(ValueError):
        SBMLevel(1, np.zeros((2, 2, 3, 3), np.float32), np.zeros((2, 2, 2), np.float32),
                 np.zeros((2, 2, 3), np.float32))


# ----------------------------------------------------------------- the job

def test_job_row_and_header(tmp_path, rng):
    src = normal_png(tmp_path / "wall_normal.png", rng, (9, 17))
    row = sbm_job(src, tmp_path / "out" / "wall_normal.sbm", {"vectors": 3, "seed": 7})
    assert row["status"] == "ok" and row["error"] is None and row["seconds"] >= 0
    assert row["kind"] == "normal" and (row["width"], row["height"]) == (17, 9)
    assert row["k"][0] == 1 and all(k <= 3 for k in row["k"])
    h = read_sbm_header(tmp_path / "out" / "wall_normal.sbm")
    assert h["source"]["name"] == "wall_normal.png" and h["source"]["sha256"] == row["sha256"]
    assert h["params"]["vectors"] == 3 and h["params"]["seed"] == 7 and h["params"]["input"] == "auto"


def test_job_height_map(tmp_path, rng):
    hgt = rng.integers(0, 65536, (16, 12, 1)).astype(np.uint16)
    src = tmp_path / "bumps.png"
    write_png(src, hgt, "uint16")
    row = sbm_job(src, tmp_path / "bumps.sbm", {"height_scale": 9.0})
    assert row["status"] == "ok" and row["kind"] == "height"
    lv0 = load_sbm(tmp_path / "bumps.sbm")[0]
    np.testing.assert_allclose(lv0.direction[:, :, 0], height_to_normals(hgt[:, :, 0] / 65535.0, 9.0), atol=2e-6)
    assert read_sbm_header(tmp_path / "bumps.sbm")["params"]["height_scale"] == 9.0


def test_job_failed_row_for_bad_input(tmp_path):
    bad = tmp_path / "bad_normal.png"
    bad.write_text("not an image")
    row = sbm_job(bad, tmp_path / "bad_normal.sbm")
    assert row["status"] == "failed" and str(bad) in row["error"]
    assert not (tmp_path / "bad_normal.sbm").exists()


def test_job_replaced_normals_reported(tmp_path, rng):
    c = encode_normals(np.tile([0.0, 0.0, 1.0], (4, 4, 1))).astype(np.float32)
    c[1, 1] = 0.5
    c[2, 2, 0] = np.nan
    src = tmp_path / "n.exr"
    write_png(src, c, "float")
    row = sbm_job(src, tmp_path / "n.sbm")
    assert row["status"] == "ok" and row["replaced_normals"] == 2
    assert read_sbm_header(tmp_path / "n.sbm")["source"]["replaced_normals"] == 2


@pytest.mark.parametrize("shape", [(1, 1), (1, 7), (5, 1), (7, 13)])
def test_job_any_size(tmp_path, rng, shape):
    src = normal_png(tmp_path / "s.png", rng, shape)
    row = sbm_job(src, tmp_path / "s.sbm")
    assert row["status"] == "ok"
    levels = load_sbm(tmp_path / "s.sbm")
    assert levels[-1].width == levels[-1].height == 1
    for lv in levels:
        np.testing.assert_allclose(lv.weight.sum(axis=-1), 1, atol=1e-6)


# ----------------------------------------------------------------- the command

def run(args):
    return CliRunner().invoke(sbm_command, [str(a) for a in args])


def test_cli_batch_folder_report_and_text(tmp_path, rng):
    src = tmp_path / "in"
    src.mkdir()
    normal_png(src / "a_normal.png", rng)
    normal_png(src / "b_n.png", rng, (8, 8))
    (src / "notes.txt").write_text("ignored: not an image extension")
    out, rep = tmp_path / "out", tmp_path / "rep.json"
    r = run([src, "-o", out, "--text", "--report", rep, "--vectors", "2"])
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in out.iterdir()) == ["a_normal.sbm", "a_normal.sbm.txt", "b_n.sbm", "b_n.sbm.txt"]
    doc = json.loads(rep.read_text())
    assert doc["summary"] == {"ok": 2, "rebuilt": 0, "skipped": 0, "failed": 0, "interrupted": 0}
    assert all(row["status"] == "ok" and row["error"] is None and row["seconds"] >= 0 for row in doc["textures"])
    assert all(lv.k <= 2 for lv in load_sbm(out / "a_normal.sbm"))


def test_cli_bad_file_fails_others_written(tmp_path, rng):
    good = normal_png(tmp_path / "good.png", rng)
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 20)
    missing = tmp_path / "missing.png"
    rep = tmp_path / "r.json"
    r = run([bad, good, "-o", tmp_path / "out", "--report", rep])
    assert r.exit_code == 1
    assert (tmp_path / "out" / "good.sbm").exists() and not (tmp_path / "out" / "bad.sbm").exists()
    rows = {row["source"]: row for row in json.loads(rep.read_text())["textures"]}
    assert rows[str(good)]["status"] == "ok"
    assert rows[str(bad)]["status"] == "failed" and str(bad) in rows[str(bad)]["error"]
    # a missing input is a usage error found before any work, as for preprocess (one batch engine)
    r = run([good, missing, "-o", tmp_path / "out2", "--report", tmp_path / "r2.json"])
    assert r.exit_code == 2 and str(missing) in r.output and "no such" in r.output
    assert not (tmp_path / "out2").exists() and not (tmp_path / "r2.json").exists()


@pytest.mark.parametrize("args", [["--vectors", "0"], ["--vectors", "lots"], ["--max-cycles", "0"],
                                  ["--input", "colour"], ["--seed", "-3"], ["--height-scale", "nan"]])
def test_cli_usage_errors_exit_2(tmp_path, rng, args):
    src = normal_png(tmp_path / "a.png", rng)
    r = run([src, "-o", tmp_path / "out", *args])
    assert r.exit_code == 2, r.output
    assert not (tmp_path / "out").exists()


def test_cli_missing_output_is_usage_error(tmp_path, rng):
    assert run([normal_png(tmp_path / "a.png", rng)]).exit_code == 2


def test_cli_skip_up_to_date_rebuild_damaged_then_force(tmp_path, rng):
    # An existing file is skipped only when it is up to date and intact (issue 13): a file that
    # is not an SBM file is rebuilt, a good one skipped untouched, and --force redoes it.
    src = normal_png(tmp_path / "a.png", rng)
    out, rep = tmp_path / "out", tmp_path / "r.json"
    out.mkdir()
    (out / "a.sbm").write_bytes(b"keep me")
    r = run([src, "-o", out, "--report", rep])
    assert r.exit_code == 0 and load_sbm(out / "a.sbm")[0].width == 20
    row = json.loads(rep.read_text())["textures"][0]
    assert row["status"] == "rebuilt" and "bad magic" in row["reason"]
    stamp = (out / "a.sbm").stat().st_mtime_ns
    r = run([src, "-o", out, "--report", rep])
    assert r.exit_code == 0 and (out / "a.sbm").stat().st_mtime_ns == stamp
    assert json.loads(rep.read_text())["textures"][0]["status"] == "skipped"
    r = run([src, "-o", out, "--force", "--report", rep])
    assert r.exit_code == 0 and load_sbm(out / "a.sbm")[0].width == 20
    assert json.loads(rep.read_text())["textures"][0]["status"] == "ok"


def test_cli_quiet_is_silent_and_jobs_do_not_change_bytes(tmp_path, rng):
    src = normal_png(tmp_path / "a.png", rng, (40, 36))
    r1 = run([src, "-o", tmp_path / "o1", "--quiet", "--jobs", "1"])
    r2 = run([src, "-o", tmp_path / "o2", "--quiet", "--jobs", "2"])
    assert r1.exit_code == r2.exit_code == 0
    assert r1.output == "" and r2.output == ""
    assert (tmp_path / "o1" / "a.sbm").read_bytes() == (tmp_path / "o2" / "a.sbm").read_bytes()


def test_cli_name_collision_fails_up_front(tmp_path, rng):
    # both inputs map to x.sbm: a usage error before any work (issue 13), naming both and the output
    a = normal_png(tmp_path / "x.png", rng)
    b = tmp_path / "x.tif"
    write_png(b, oiio.ImageBuf(str(a)).get_pixels(oiio.UINT8), "uint8")
    r = run([a, b, "-o", tmp_path / "out", "--report", tmp_path / "r.json"])
    assert r.exit_code == 2
    assert str(a) in r.output and str(b) in r.output and str(tmp_path / "out" / "x.sbm") in r.output
    assert not (tmp_path / "out").exists() and not (tmp_path / "r.json").exists()
    r = run([a, b, "-o", tmp_path / "out", "--keep-extension"])
    assert r.exit_code == 0 and sorted(p.name for p in (tmp_path / "out").iterdir()) == ["x.png.sbm", "x.tif.sbm"]


def test_cli_two_channel_needs_input_flag(tmp_path, rng):
    p = tmp_path / "rg.png"
    write_png(p, rng.integers(0, 256, (6, 6, 2)).astype(np.uint8))
    assert run([p, "-o", tmp_path / "out"]).exit_code == 1
    assert run([p, "-o", tmp_path / "out", "--input", "normal"]).exit_code == 0


def test_cli_magic_constant_documented():
    assert MAGIC == b"\x89FTXSBM\n" and len(MAGIC) == 8
