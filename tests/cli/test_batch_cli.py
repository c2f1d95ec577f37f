"""The batch commands' shared surface: shards, --keep-extension, the report format, verify, messages."""

import json
import os
import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from fourtex.bump.normals import encode_normals
from fourtex.cli.main import main
from fourtex.io.images import write_image


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def library(folder, rng, n=7):
    for i in range(n):
        sub = folder / ("a" if i % 2 else "b") / ("deep" if i % 3 == 0 else "")
        sub.mkdir(parents=True, exist_ok=True)
        write_image(sub / f"t{i}.png", rng.random((8 + i, 9, 3)))
    return folder


def names(out):
    return sorted(str(p.relative_to(out)) for p in Path(out).rglob("*.ftex"))


def test_shards_union_is_the_batch_without_overlap_and_stable(tmp_path, rng):
    src = library(tmp_path / "lib", rng)
    everything = tmp_path / "all"
    assert run("preprocess", src, "-o", everything, "-j", "1", "-q").exit_code == 0
    out = tmp_path / "sharded"
    seen = []
    for i in (1, 2, 3):
        rep = tmp_path / f"s{i}.json"
        r = run("preprocess", src, "-o", out, "-j", "1", "--shard", f"{i}/3", "--report", rep)
        assert r.exit_code == 0, r.output
        assert r.output.rstrip().endswith(f"(shard {i}/3)")
        doc = json.loads(rep.read_text())
        assert doc["shard"] == [i, 3] and {row["status"] for row in doc["textures"]} <= {"ok"}
        seen += [row["source"] for row in doc["textures"]]
    assert len(seen) == len(set(seen)) == 7
    assert names(out) == names(everything)
    for b in names(out):  # the same bundles as one run
        assert (out / b / "mip.exr").read_bytes() == (everything / b / "mip.exr").read_bytes()
    # stable: the same split again (everything already written: all skipped)
    for i in (1, 2, 3):
        rep = tmp_path / f"again{i}.json"
        assert run("preprocess", src, "-o", out, "--shard", f"{i}/3", "--report", rep, "-q").exit_code == 0
        doc = json.loads(rep.read_text())
        assert [row["source"] for row in doc["textures"]] == \
            [row["source"] for row in json.loads((tmp_path / f"s{i}.json").read_text())["textures"]]
        assert {row["status"] for row in doc["textures"]} <= {"skipped"}


def test_an_empty_shard_is_no_error(tmp_path, rng):
    write_image(tmp_path / "one.png", rng.random((4, 4, 3)))
    codes = [run("preprocess", tmp_path / "one.png", "-o", tmp_path / "o", "--shard", f"{i}/5", "-q").exit_code
             for i in range(1, 6)]
    assert codes == [0] * 5 and names(tmp_path / "o") == ["one.ftex"]


def test_keep_extension_and_its_hint(tmp_path, rng):
    for ext in ("jpg", "png"):  # PNG bytes under both names (a JPEG would not read back exactly)
        write_image(tmp_path / "g.png", rng.random((8, 8, 3)))
        os.replace(tmp_path / "g.png", tmp_path / f"gravel.{ext}")
    r = run("preprocess", tmp_path, "-o", tmp_path / "out")
    assert r.exit_code == 2 and "--keep-extension" in r.output
    r = run("preprocess", tmp_path, "-o", tmp_path / "out", "--keep-extension", "-q", "-j", "1")
    assert r.exit_code == 0 and names(tmp_path / "out") == ["gravel.jpg.ftex", "gravel.png.ftex"]


def test_report_format_is_shared_by_both_commands(tmp_path, rng):
    n = rng.normal(0, 0.3, (8, 8, 3))
    n[:, :, 2] = 1
    write_image(tmp_path / "w_n.png", encode_normals(n / np.linalg.norm(n, axis=2, keepdims=True)),
                encoding="linear")
    docs = {}
    for cmd in ("preprocess", "sbm"):
        rep = tmp_path / f"{cmd}.json"
        assert run(cmd, tmp_path / "w_n.png", "-o", tmp_path / cmd, "-q", "--report", rep).exit_code == 0
        docs[cmd] = json.loads(rep.read_text())
    common = {"source", "output", "status", "reason", "seconds", "attempts", "error", "warnings", "timings",
              "width", "height"}
    for cmd, doc in docs.items():
        assert set(doc) == {"format", "version", "command", "fourtex_version", "executor", "shard", "output",
                            "params", "summary", "seconds", "textures", "ignored", "orphans"}
        assert doc["ignored"] == [] and doc["orphans"] == []
        assert doc["format"] == "fourtex-batch-report" and doc["command"] == cmd
        assert doc["summary"] == {"ok": 1, "rebuilt": 0, "skipped": 0, "failed": 0, "interrupted": 0}
        row = doc["textures"][0]
        assert common <= set(row) and row["status"] == "ok" and row["reason"] == "new" and row["attempts"] == 1
        assert row["width"] == row["height"] == 8 and row["source"] == str(tmp_path / "w_n.png")
    assert docs["sbm"]["textures"][0]["output"] == str(tmp_path / "sbm" / "w_n.sbm")


def test_verify_an_output_tree(tmp_path, rng):
    src = library(tmp_path / "lib", rng, 3)
    n = rng.normal(0, 0.3, (8, 8, 3))
    n[:, :, 2] = 1
    write_image(src / "b" / "w_n.png", encode_normals(n / np.linalg.norm(n, axis=2, keepdims=True)),
                encoding="linear")
    out = tmp_path / "out"
    assert run("preprocess", src, "-o", out, "-q", "-j", "1").exit_code == 0
    assert run("sbm", src / "b" / "w_n.png", "-o", out / "sbm", "-q").exit_code == 0
    r = run("verify", out)
    assert r.exit_code == 0
    assert re.fullmatch(rf"verify: 5 valid, 0 damaged, 0 unverified \(4 bundles, 1 SBM files\) in [\d.]+ s -> {out}\n",
                        r.output), r.output
    (out / "b" / "deep" / "t0.ftex" / "mip.exr").write_bytes(b"x")
    (out / "a" / ".t1.ftex.abcd_123.tmp").mkdir()
    sbm = out / "sbm" / "w_n.sbm"
    sbm.write_bytes(sbm.read_bytes()[:-4])
    r = run("verify", out, "--json")
    assert r.exit_code == 1
    doc = json.loads(r.output)
    assert doc["summary"] == {"valid": 3, "damaged": 2, "unverified": 0}
    assert doc["temporaries"] == [str(out / "a" / ".t1.ftex.abcd_123.tmp")]
    bad = {Path(o["path"]).name: o["problems"] for o in doc["outputs"] if o["status"] == "damaged"}
    assert bad["t0.ftex"][0].startswith("mip.exr: 1 bytes") and "truncated" in bad["w_n.sbm"][0]
    r = run("verify", out / "b" / "deep" / "t0.ftex")
    assert r.exit_code == 1 and "damaged:" in r.output
    assert run("verify", tmp_path / "lib").exit_code == 2  # no outputs there


def test_damaged_normal_map_bundle_is_named_by_inspect(tmp_path, rng):
    n = rng.normal(0, 0.3, (8, 8, 3))
    n[:, :, 2] = 1
    write_image(tmp_path / "w_n.png", encode_normals(n / np.linalg.norm(n, axis=2, keepdims=True)),
                encoding="linear")
    assert run("preprocess", tmp_path / "w_n.png", "-o", tmp_path / "o", "-q").exit_code == 0
    (tmp_path / "o" / "w_n.ftex" / "normals.sbm").write_bytes(b"junk")
    r = run("inspect", tmp_path / "o" / "w_n.ftex")
    assert r.exit_code == 1 and "normals.sbm: 4 bytes" in r.output and "DAMAGED" in r.output


@pytest.mark.parametrize("bad", [["--shard", "0/2"], ["--shard", "3/2"], ["--report", "r.csv"], ["-j", "0"]])
def test_batch_usage_errors(tmp_path, rng, bad):
    write_image(tmp_path / "a.png", rng.random((4, 4, 3)))
    for cmd in ("preprocess", "sbm"):
        r = run(cmd, tmp_path / "a.png", "-o", tmp_path / "o", *bad)
        assert r.exit_code == 2, (cmd, r.output)
    assert not (tmp_path / "o").exists()
