"""Atomic writes: an output appears complete or not at all, even when the rename fails or processes race."""

import os
import subprocess
import sys
import textwrap

import pytest

from fourtex.core.errors import FourtexError
from fourtex.io import atomic
from fourtex.io.atomic import atomic_dir, atomic_group, atomic_open, atomic_path, atomic_write
from helpers import memory_tmpdir


def test_atomic_write_leaves_old_file_on_failure(tmp_path):
    p = tmp_path / "a.sbm"
    p.write_bytes(b"old")
    with pytest.raises(RuntimeError), atomic_open(p) as f:
        f.write(b"partial")
        raise RuntimeError("disk full")
    assert p.read_bytes() == b"old"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a.sbm"]


def test_failed_rename_onto_a_folder_removes_the_temporary(tmp_path):
    (tmp_path / "x.png").mkdir()
    with pytest.raises(FourtexError, match="not a regular file"):
        atomic_write(tmp_path / "x.png", b"abc")
    assert sorted(x.name for x in tmp_path.iterdir()) == ["x.png"]


def test_failed_os_replace_removes_the_temporary(tmp_path, monkeypatch):
    def refuse(a, b):
        raise PermissionError(13, "Permission denied", str(b))

    monkeypatch.setattr(atomic.os, "replace", refuse)
    with pytest.raises(PermissionError):
        atomic_write(tmp_path / "a.json", "{}")
    with pytest.raises(PermissionError), atomic_path(tmp_path / "b.exr") as tmp:
        tmp.write_bytes(b"x")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("target", ["/dev/null", "fifo"])
def test_special_files_are_never_replaced(tmp_path, target):
    if target == "fifo":
        target = tmp_path / "x.png"
        os.mkfifo(target)
    with pytest.raises(FourtexError, match="not a regular file"):
        atomic_write(target, b"abc")
    assert not os.path.isfile(target)
    assert [p.name for p in tmp_path.iterdir()] == ([] if str(target) == "/dev/null" else ["x.png"])


def test_atomic_dir_refuses_a_file_in_the_way(tmp_path):
    (tmp_path / "b.ftex").write_text("not a bundle")
    with pytest.raises(FourtexError, match="not a folder"), atomic_dir(tmp_path / "b.ftex") as d:
        (d / "f").write_text("x")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.ftex"]


def test_group_renames_all_or_none(tmp_path):
    with pytest.raises(RuntimeError), atomic_group():
        atomic_write(tmp_path / "a.txt", "a")
        atomic_write(tmp_path / "b.txt", "b")
        assert not (tmp_path / "a.txt").exists()  # not before the group ends
        raise RuntimeError("third output failed")
    assert list(tmp_path.iterdir()) == []
    with atomic_group():
        atomic_write(tmp_path / "a.txt", "a")
        with atomic_group():  # nested groups join the outer one
            atomic_write(tmp_path / "b.txt", "b")
    assert sorted(p.read_text() for p in tmp_path.iterdir()) == ["a", "b"]


def test_written_reads_back_what_the_group_will_rename(tmp_path, monkeypatch):
    target = tmp_path / "a.txt"
    target.write_text("old")
    assert atomic.written(target) == target  # outside a group: the file itself
    with atomic_group():
        assert atomic.written(target) == target  # not written in this group yet
        atomic_write(target, "first")
        atomic_write(target, "second")
        pending = atomic.written(target)
        assert pending != target and pending.read_text() == "second" and target.read_text() == "old"
        monkeypatch.chdir(tmp_path)
        assert atomic.written("a.txt") == pending  # a relative spelling of the same path
    assert target.read_text() == "second" and not pending.exists()


_RACER = textwrap.dedent("""
    import sys
    from pathlib import Path
    from fourtex.io import atomic
    if sys.argv[3] == "fallback":
        atomic._renameat2 = None
    dst = Path(sys.argv[1])
    for i in range(int(sys.argv[2])):
        with atomic.atomic_dir(dst) as tmp:
            for name in ("manifest.json", "mip.exr", "freqsets.exr"):
                (tmp / name).write_text(f"{sys.argv[4]} {i}")
""")


@pytest.mark.parametrize("mode", ["exchange", "fallback"])
def test_two_processes_replacing_one_bundle_never_fail(tmp_path, mode):
    if mode == "exchange" and atomic._renameat2 is None:
        pytest.skip("renameat2 is not available here")
    tmp_path = memory_tmpdir(tmp_path)  # the race, not the disk's fsync latency, is under test
    dst = tmp_path / "b.ftex"
    procs = [subprocess.Popen([sys.executable, "-c", _RACER, str(dst), "200", mode, tag],
                              stderr=subprocess.PIPE, text=True) for tag in "AB"]
    errs = [p.communicate(timeout=120)[1] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], errs
    contents = {(dst / n).read_text() for n in ("manifest.json", "mip.exr", "freqsets.exr")}
    assert len(contents) == 1 and contents.pop() in {"A 199", "B 199"}  # one complete bundle, the last one
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.ftex"]  # no temporaries or old copies
