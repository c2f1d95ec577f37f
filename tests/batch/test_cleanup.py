"""Temporaries of killed runs: made by the real atomic writers in a process that dies mid-write."""

import os
import subprocess
import sys
import time

from fourtex.batch.cleanup import find_temporaries, remove_temporaries, temporaries_of

DIE_MID_WRITE = """
import os, sys
from pathlib import Path
from fourtex.io.atomic import atomic_dir, atomic_path
out = Path(sys.argv[1])
with atomic_dir(out / "brick.ftex") as tmp:
    (tmp / "mip.exr").write_bytes(b"half")
    with atomic_path(out / "sub" / "a.sbm") as f:
        f.write_bytes(b"half")
        with atomic_path(out / "sub" / "a.sbm.txt") as g:
            g.write_bytes(b"half")
            os._exit(9)  # killed mid-write: nothing is cleaned up
"""


def killed_run(out):
    subprocess.run([sys.executable, "-c", DIE_MID_WRITE, str(out)], check=False, timeout=120)


def test_temporaries_of_a_killed_run_are_found_and_removed_and_nothing_else(tmp_path):
    out = tmp_path / "out"
    (out / "sub").mkdir(parents=True)
    keep = [out / ".brick.ftex.keep", out / ".other.ftex.abcdefgh.tmp", out / "sub" / ".a.sbm.orig",
            out / ".git", out / "brick.ftex.abcdefgh.tmp", out / "sub" / ".b.abcdefgh.tmp.sbm"]
    for p in keep:
        p.mkdir() if p.suffix in (".tmp", "") else p.write_text("user's")
    killed_run(out)
    outputs = [out / "brick.ftex", out / "sub" / "a.sbm"]
    found = temporaries_of(outputs)
    assert len(found) == 3
    assert {p.parent for p in found} == {out, out / "sub"}
    assert set(find_temporaries(out)) >= set(found)
    assert not remove_temporaries(outputs, older_than=time.time() - 3600)  # made after that: kept
    assert sorted(remove_temporaries(outputs, older_than=time.time() + 1)) == sorted(found)
    assert temporaries_of(outputs) == []
    assert all(p.exists() for p in keep)


def test_newer_than_window(tmp_path):
    killed_run(tmp_path)
    outputs = [tmp_path / "brick.ftex", tmp_path / "sub" / "a.sbm"]
    found = temporaries_of(outputs)
    old = time.time() - 7200
    os.utime(found[0], (old, old))
    removed = remove_temporaries(outputs, newer_than=time.time() - 3600)
    assert sorted(removed) == sorted(found[1:])
    assert temporaries_of(outputs) == found[:1]
