"""Orphans and ``--prune`` (issue 22): only fourtex outputs, atomic removal, shards that split the work."""

import json
import os
import shutil

import pytest
from click.testing import CliRunner
from hypothesis import given
from hypothesis import strategies as st

import fourtex.batch.prune as prune_mod
from fourtex.batch.cleanup import temporary_pattern
from fourtex.batch.prune import find_orphans, prune
from fourtex.cli.main import main
from fourtex.formats.sbmfile import MAGIC
from fourtex.io.images import write_image
from helpers import fuzz


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def fake_bundle(path, fmt="fourtex-bundle"):
    path.mkdir(parents=True)
    (path / "manifest.json").write_text(json.dumps({"format": fmt}))
    (path / "mip.exr").write_bytes(b"x" * 10)
    return path


def tree(root):
    """Every file under root with its bytes (hidden names included)."""
    return {os.path.relpath(os.path.join(h, f), root): open(os.path.join(h, f), "rb").read()
            for h, _, files in os.walk(root) for f in files}


def test_only_fourtex_outputs_that_no_input_maps_to(tmp_path):
    out = tmp_path / "out"
    kept = fake_bundle(out / "kept.ftex")
    gone = fake_bundle(out / "sub" / "gone.ftex")
    fake_bundle(out / "other.ftex", fmt="someone-else")        # not ours: a manifest of another format
    (out / "broken.ftex").mkdir()                                 # no manifest: not recognisably ours
    (out / "broken.ftex" / "manifest.json").write_text("{not json")
    fake_bundle(out / ".gone.ftex.abcdefgh.tmp")                  # a temporary: hidden, never entered
    (out / "README.ftex").write_text("a file, not a folder")
    (out / "notes.txt").write_text("x")
    fake_bundle(out / "kept.ftex" / "inner.ftex")                 # never inside a bundle
    (out / "a.sbm").write_bytes(MAGIC + b"rest")
    (out / "not.sbm").write_bytes(b"junk")
    assert find_orphans(out, [kept], suffix=".ftex") == [str(gone)]
    assert find_orphans(out, [], suffix=".sbm") == [str(out / "a.sbm")]
    before = tree(out)
    removed, failed = prune([str(gone)])
    assert removed == [str(gone)] and failed == []
    after = tree(out)
    assert {k for k in before if k not in after} == {"sub/gone.ftex/manifest.json", "sub/gone.ftex/mip.exr"}
    assert all(after[k] == before[k] for k in after)  # nothing else changed, byte for byte
    assert find_orphans(tmp_path / "missing", [], suffix=".ftex") == []


def test_an_sbm_orphan_goes_with_its_text_export(tmp_path):
    (tmp_path / "a.sbm").write_bytes(MAGIC + b"x")
    (tmp_path / "a.sbm.txt").write_text("export")
    (tmp_path / "b.txt").write_text("unrelated")
    removed = prune(find_orphans(tmp_path, [], suffix=".sbm"))
    assert removed == ([str(tmp_path / "a.sbm"), str(tmp_path / "a.sbm.txt")], [])
    assert sorted(os.listdir(tmp_path)) == ["b.txt"]


def test_removal_is_a_rename_first(tmp_path, monkeypatch):
    """Killed between the rename and the deletion: the bundle is gone from its path whole, and what is left
    is a temporary the cleanup of the next run recognises as this output's."""
    gone = fake_bundle(tmp_path / "gone.ftex")
    monkeypatch.setattr(prune_mod.shutil, "rmtree", lambda p: (_ for _ in ()).throw(KeyboardInterrupt()))
    with pytest.raises(KeyboardInterrupt):
        prune([str(gone)])
    left = os.listdir(tmp_path)
    assert not gone.exists() and len(left) == 1 and temporary_pattern(gone).match(left[0])
    assert sorted(os.listdir(tmp_path / left[0])) == ["manifest.json", "mip.exr"]  # whole


@fuzz(25)
@given(names=st.lists(st.text("abcXYZ_", min_size=1, max_size=6), min_size=1, max_size=12, unique_by=str.casefold),
       count=st.integers(1, 5))
def test_shards_split_the_orphans_exactly(tmp_path_factory, names, count):
    out = tmp_path_factory.mktemp("o")
    for i, n in enumerate(names):
        fake_bundle(out / ("d" if i % 2 else "") / f"{n}.ftex")
    every = find_orphans(out, [], suffix=".ftex")
    parts = [find_orphans(out, [], suffix=".ftex", shard=(i, count)) for i in range(1, count + 1)]
    assert sorted(p for part in parts for p in part) == every and len(every) == len(names)


def make_inputs(folder, rng, names):
    folder.mkdir(parents=True, exist_ok=True)
    for n in names:
        write_image(folder / n, rng.random((8, 8, 3)))


def test_cli_reports_orphans_and_prunes_with_the_flag(tmp_path, rng):
    src, out = tmp_path / "in", tmp_path / "out"
    make_inputs(src, rng, ["a.png", "b.png", "c.png"])
    assert invoke("preprocess", src, "-o", out, "-q").exit_code == 0
    (src / "b.png").unlink()
    (out / "mine.txt").write_text("a user's file")
    r = invoke("preprocess", src, "-o", out, "--report", tmp_path / "r.json")
    assert r.exit_code == 0, r.output
    assert "; 1 orphan under" in r.stderr and "--prune removes them" in r.stderr
    orphans = json.loads((tmp_path / "r.json").read_text())["orphans"]
    assert orphans == [{"output": str(out / "b.ftex"), "pruned": False}]
    assert (out / "b.ftex").is_dir()  # without --prune nothing is removed
    r = invoke("preprocess", src, "-o", out, "--prune", "--report", tmp_path / "r.json")
    assert r.exit_code == 0 and "pruned 1 orphan" in r.stderr
    orphans = json.loads((tmp_path / "r.json").read_text())["orphans"]
    assert orphans == [{"output": str(out / "b.ftex"), "pruned": True}]
    assert sorted(os.listdir(out)) == ["a.ftex", "c.ftex", "mine.txt"]
    assert invoke("verify", out).exit_code == 0


def test_shards_on_one_folder_never_prune_each_others_outputs(tmp_path, rng):
    src, out = tmp_path / "in", tmp_path / "out"
    names = [f"t{k}.png" for k in range(8)]
    make_inputs(src, rng, names)
    for i in (1, 2):
        assert invoke("preprocess", src, "-o", out, "-q", "--shard", f"{i}/2", "--prune").exit_code == 0
    assert sorted(os.listdir(out)) == sorted(n.replace(".png", ".ftex") for n in names)  # nothing pruned
    for n in names[:5]:
        (src / n).unlink()
    reports = []
    for i in (1, 2):
        r = invoke("preprocess", src, "-o", out, "-q", "--shard", f"{i}/2", "--prune",
                   "--report", tmp_path / f"{i}.json")
        assert r.exit_code == 0, r.output
        reports.append({o["output"] for o in json.loads((tmp_path / f"{i}.json").read_text())["orphans"]})
    assert not reports[0] & reports[1]  # each orphan pruned by one shard only
    assert reports[0] | reports[1] == {str(out / n.replace(".png", ".ftex")) for n in names[:5]}
    assert sorted(os.listdir(out)) == sorted(n.replace(".png", ".ftex") for n in names[5:])


def test_sbm_prunes_its_own_outputs_only(tmp_path, rng):
    from helpers import SAMPLES

    src, out = tmp_path / "in", tmp_path / "out"
    src.mkdir()
    shutil.copy(SAMPLES / "normals" / "grid_normal.png", src / "a_normal.png")
    shutil.copy(SAMPLES / "normals" / "grid_normal.png", src / "b_normal.png")
    assert invoke("sbm", src, "-o", out, "-q", "--vectors", "1", "--text").exit_code == 0
    make_inputs(out / "colour", rng, ["x.png"])
    assert invoke("preprocess", out / "colour", "-o", out, "-q").exit_code == 0  # a bundle in the same folder
    (src / "b_normal.png").unlink()
    r = invoke("sbm", src, "-o", out, "-q", "--vectors", "1", "--text", "--prune")
    assert r.exit_code == 0, r.output
    assert sorted(os.listdir(out)) == ["a_normal.sbm", "a_normal.sbm.txt", "colour", "x.ftex"]
