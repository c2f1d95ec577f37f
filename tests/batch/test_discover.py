"""Discovery: recursion, extension rules, output paths, collisions and shards."""

import hashlib
import os

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fourtex.batch.discover import (
    CollisionError,
    Task,
    discover,
    find_inputs,
    is_image_name,
    parse_shard,
    shard,
    shard_of,
)
from fourtex.core.constants import IMAGE_EXTENSIONS
from fourtex.core.errors import FourtexError


def touch(path):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"x")
    return path


def test_recursive_by_extension_in_any_case_skipping_hidden_and_bundles(tmp_path):
    lib = tmp_path / "lib"
    for rel in ["a.png", "sub/B.JPG", "sub/deep/c.Tif", "notes.txt", ".hidden.png", ".git/d.png",
                "old.ftex/mip.exr", "sub/e.ftex/x.png"]:
        touch(lib / rel)
    tasks = discover([lib], tmp_path / "out")
    assert [t.key for t in tasks] == ["a.ftex", "sub/B.ftex", "sub/deep/c.ftex"]
    assert tasks[1] == Task(str(lib / "sub/B.JPG"), str(tmp_path / "out/sub/B.ftex"), False, "sub/B.ftex")


def test_direct_files_land_at_the_top_and_duplicates_count_once(tmp_path):
    a = touch(tmp_path / "x" / "wall_n.png")
    os.symlink(a, tmp_path / "link.png")
    tasks = discover([a, tmp_path / "x", tmp_path / "link.png"], tmp_path / "out", suffix=".sbm")
    assert [(t.key, t.normal_map) for t in tasks] == [("wall_n.sbm", True)]


def test_missing_path_is_an_error(tmp_path):
    with pytest.raises(FourtexError, match="no such file or folder"):
        discover([tmp_path / "nope"], tmp_path / "out")


@pytest.mark.parametrize("names", [("gravel.jpg", "gravel.png"), ("tex.png", "TEX.png"), ("Tex.PNG", "tex.png")])
def test_collisions_name_every_source_and_the_output(tmp_path, names):
    for n in names:
        touch(tmp_path / "in" / n)
    if len(os.listdir(tmp_path / "in")) < 2:
        pytest.skip("case-insensitive file system: the two files are one")
    with pytest.raises(CollisionError) as e:
        discover([tmp_path / "in"], tmp_path / "out")
    (output, sources), = e.value.collisions.items()
    assert sorted(os.path.basename(s) for s in sources) == sorted(names)
    assert output.casefold() == str(tmp_path / "out" / f"{names[0].split('.')[0]}.ftex").casefold()
    assert all(n in str(e.value) for n in names) and "--keep-extension" in str(e.value)


def test_keep_extension_separates_extensions_but_not_case(tmp_path):
    touch(tmp_path / "in" / "gravel.jpg")
    touch(tmp_path / "in" / "gravel.png")
    tasks = discover([tmp_path / "in"], tmp_path / "out", keep_extension=True)
    assert [t.key for t in tasks] == ["gravel.jpg.ftex", "gravel.png.ftex"]
    touch(tmp_path / "c" / "tex.png")
    touch(tmp_path / "c" / "tex.PNG")
    with pytest.raises(CollisionError, match="rename one of them"):
        discover([tmp_path / "c"], tmp_path / "out", keep_extension=True)


def test_collision_between_direct_names(tmp_path):
    a, b = touch(tmp_path / "a" / "brick.png"), touch(tmp_path / "b" / "brick.png")
    with pytest.raises(CollisionError) as e:
        discover([a, b], tmp_path / "out")
    assert list(e.value.collisions.values()) == [[str(a), str(b)]]


def test_parse_shard():
    assert parse_shard("2/4") == (2, 4) and parse_shard(" 1 / 1 ") == (1, 1)
    for bad in ("0/3", "4/3", "1", "a/b", "1/0", "-1/2"):
        with pytest.raises(ValueError):
            parse_shard(bad)


keys = st.lists(st.text(st.characters(codec="utf-8", exclude_characters="\0"), min_size=1, max_size=12)
                .map(lambda s: s + ".ftex"), unique=True, max_size=40)


@settings(max_examples=60, deadline=None)
@given(keys, st.integers(1, 9))
def test_shards_partition_the_tasks_stably(keys, n):
    tasks = [Task(f"/in/{k}", f"/out/{k}", False, k) for k in keys]
    parts = [shard(tasks, i, n) for i in range(1, n + 1)]
    assert sorted(t.key for p in parts for t in p) == sorted(keys)  # union is everything, no overlap
    assert all(p == [t for t in tasks if t in p] for p in parts)  # order kept
    # stable: another run, another order, another machine's absolute paths, one texture more
    moved = [Task(f"/elsewhere/{t.key}", f"/o2/{t.key}", False, t.key) for t in reversed(tasks)]
    moved.append(Task("/x/new.png", "/o2/zz-new.ftex", False, "zz-new.ftex"))
    for i in range(1, n + 1):
        assert {t.key for t in shard(moved, i, n)} - {"zz-new.ftex"} == {t.key for t in parts[i - 1]}


def test_shard_of_is_the_documented_function_of_the_key():
    # docs/batch.md: first 8 bytes of SHA-256(key) as a big-endian integer, modulo N, plus 1;
    # a change would reshuffle every CI matrix's caches
    for k in ("brick.ftex", "sub/gray.ftex", "a.sbm"):
        assert shard_of(k, 7) == int(hashlib.sha256(k.encode()).hexdigest()[:16], 16) % 7 + 1


# ---------------------------------------------------------------- issue 22: one extension rule, ignored files


def test_one_extension_rule_for_named_files_and_folders(tmp_path):
    lib = tmp_path / "lib"
    for rel in ["a.gif", "b.PNG", "c.dds", "d.tx", "notes.txt", ".DS_Store", ".cache/e.png", "old.ftex/mip.exr"]:
        touch(lib / rel)
    found = find_inputs([lib], tmp_path / "out")
    assert [t.key for t in found.tasks] == ["a.ftex", "b.ftex", "c.ftex"]  # a .gif in a folder is an input
    assert sorted((os.path.relpath(p, lib), why) for p, why in found.ignored) == [
        (".DS_Store", "hidden"), (".cache", "hidden"), ("d.tx", "not an image extension"),
        ("notes.txt", "not an image extension"), ("old.ftex", "a bundle")]
    # named directly: the same rule (the .gif is processed, the .txt refused naming the file)
    assert [t.key for t in discover([lib / "a.gif"], tmp_path / "out")] == ["a.ftex"]
    with pytest.raises(FourtexError, match=r"notes\.txt: not an image file: '\.txt' is not one of the extensions"):
        discover([lib / "notes.txt"], tmp_path / "out")
    assert all(is_image_name("x" + ext.upper()) for ext in IMAGE_EXTENSIONS)


@pytest.mark.parametrize("pattern, expect", [
    ("*_nm.png", {"top_NM.png", "sub/deep/wall_nm.PNG"}),   # no '/': the name, at any depth, any case
    ("sub/*", {"sub/plain.png", "sub/deep/wall_nm.PNG"}),    # with '/': the path relative to the root
    ("SUB/DEEP/*.png", {"sub/deep/wall_nm.PNG"}),
    ("lib/*", set()),                                        # the root's own name is not part of the path
    ("plain.png", {"plain.png", "sub/plain.png"}),
])
def test_normal_map_globs_match_relative_to_the_input_root_ignoring_case(tmp_path, pattern, expect):
    lib = tmp_path / "lib"
    for rel in ["top_NM.png", "plain.png", "sub/plain.png", "sub/deep/wall_nm.PNG"]:
        touch(lib / rel)
    for spelled in (lib, os.path.relpath(lib), str(lib) + "/./"):  # however the root is typed
        tasks = discover([spelled], tmp_path / "out", normal_globs=[pattern], keep_extension=True)
        got = {os.path.relpath(t.source, spelled) for t in tasks if t.normal_map}
        assert got == expect, (spelled, got)
    named = discover([lib / "sub" / "deep" / "wall_nm.PNG"], tmp_path / "o2", normal_globs=["sub/*"])
    assert not named[0].normal_map  # named directly: its root is its own folder, the path is its name
