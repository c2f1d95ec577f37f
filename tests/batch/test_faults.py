"""Process faults during a batch, as a render farm meets them: a worker killed (the out-of-memory
killer's kill -9), the parent killed, Ctrl-C / SIGTERM to the parent.

Each test runs the real ``fourtex`` command in a subprocess with two jobs at once -- two
worker processes (``--executor processes``) or, for signals, two threads too (the default
executor) -- and synchronises on files (the first bundle to appear), never on sleeps;
timeouts are generous for a loaded machine.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import psutil
import pytest

from fourtex import load_bundle
from fourtex.io.images import write_image

FOURTEX = Path(sys.executable).parent / "fourtex"
START_TIMEOUT = 120.0  # spawning workers and loading numba caches on a loaded machine


def make_batch(folder: Path, count: int, size: int = 192) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(13)
    paths = []
    for i in range(count):
        p = folder / f"t{i:02d}.png"
        write_image(p, rng.random((size, size, 3)))
        paths.append(p)
    return paths


def bundles(out: Path) -> list[Path]:
    return sorted(p.parent for p in out.glob("*.ftex/manifest.json"))


def temporaries(out: Path) -> list[Path]:
    return sorted(p for p in out.rglob(".*") if p.name.endswith(".tmp") or ".tmp." in p.name
                  or p.name.endswith(".old"))


def wait_for(predicate, timeout: float, what: str, proc=None):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"fourtex exited ({proc.returncode}) before {what}")
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


def start(args, **kw):
    return subprocess.Popen([str(FOURTEX), *map(str, args)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, **kw)


def workers_of(proc) -> list[psutil.Process]:
    """The batch's worker processes (children running the fourtex worker loop)."""
    def found():
        kids = [k for k in psutil.Process(proc.pid).children() if "spawn_main" in " ".join(_cmdline(k))]
        return kids if len(kids) >= 2 else None
    return wait_for(found, START_TIMEOUT, "two worker processes", proc)


def _cmdline(p: psutil.Process) -> list[str]:
    try:
        return p.cmdline()  # a spawned worker runs multiprocessing.spawn's spawn_main
    except psutil.Error:
        return []


def assert_complete(out: Path, names):
    assert [b.name for b in bundles(out)] == sorted(f"{n}.ftex" for n in names)
    for b in bundles(out):
        loaded = load_bundle(b)
        assert loaded.levels[0].shape[:2] == (loaded.height, loaded.width)


def test_a_killed_worker_is_replaced_and_its_texture_retried(tmp_path):
    src = make_batch(tmp_path / "in", 6)
    out, rep = tmp_path / "out", tmp_path / "r.json"
    proc = start(["preprocess", tmp_path / "in", "-o", out, "-j", "2", "--executor", "processes", "--report", rep])
    victims = workers_of(proc)
    wait_for(lambda: bundles(out), START_TIMEOUT, "the first bundle", proc)
    victims[0].kill()  # what the out-of-memory killer does
    _, err = proc.communicate(timeout=START_TIMEOUT)
    assert proc.returncode == 0, err
    assert_complete(out, [p.stem for p in src])
    assert temporaries(out) == []
    rows = json.loads(rep.read_text())["textures"]
    assert {r["status"] for r in rows} == {"ok"}
    assert sorted(r["attempts"] for r in rows)[-1] == 2  # the killed worker's texture ran again


def test_killing_the_parent_kills_its_workers(tmp_path):
    make_batch(tmp_path / "in", 16)
    out = tmp_path / "out"
    proc = start(["preprocess", tmp_path / "in", "-o", out, "-j", "2", "--executor", "processes"])
    kids = workers_of(proc)
    wait_for(lambda: bundles(out), START_TIMEOUT, "the first bundle", proc)
    proc.kill()
    proc.wait(timeout=30)
    at_kill = len(bundles(out))
    gone, alive = psutil.wait_procs(kids, timeout=30)
    assert alive == [], f"workers outlived their parent: {alive}"
    # a worker may have been renaming its bundle into place at the very moment
    assert len(bundles(out)) <= at_kill + len(kids) < 16
    for b in bundles(out):
        load_bundle(b)
    # the next run removes the killed run's temporary folders and finishes the batch
    r = subprocess.run([str(FOURTEX), "preprocess", str(tmp_path / "in"), "-o", str(out), "-j", "1", "-q"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert len(bundles(out)) == 16 and temporaries(out) == []


@pytest.mark.parametrize("executor", ["local", "processes"])
@pytest.mark.parametrize("to_group, sig", [(True, signal.SIGINT), (False, signal.SIGTERM)],
                         ids=["ctrl-c", "sigterm"])
def test_a_signal_stops_after_the_current_textures(tmp_path, to_group, sig, executor):
    make_batch(tmp_path / "in", 16)
    out, rep = tmp_path / "out", tmp_path / "r.json"
    # Ctrl-C on a terminal signals the whole foreground process group, workers included
    proc = start(["preprocess", tmp_path / "in", "-o", out, "-j", "2", "--executor", executor, "--report", rep],
                 start_new_session=True)
    kids = workers_of(proc) if executor == "processes" else []  # local: threads of the command
    wait_for(lambda: bundles(out), START_TIMEOUT, "the first bundle", proc)
    if to_group:
        os.killpg(proc.pid, sig)
    else:
        proc.send_signal(sig)
    _, err = proc.communicate(timeout=START_TIMEOUT)
    assert proc.returncode == 130, err
    written = len(bundles(out))
    assert 1 <= written < 16
    assert f"{written} written" in err, err
    assert temporaries(out) == []
    summary = json.loads(rep.read_text())["summary"]
    assert summary == {"ok": written, "rebuilt": 0, "skipped": 0, "failed": 0, "interrupted": 16 - written}
    assert psutil.wait_procs(kids, timeout=30)[1] == []
    for b in bundles(out):
        load_bundle(b)
