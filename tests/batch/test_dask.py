"""The Dask executor on a LocalCluster (127.0.0.1, two worker processes) inside the test suite."""

import json
import logging
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

distributed = pytest.importorskip("distributed")

from fourtex import load_bundle  # noqa: E402
from fourtex.batch import dask_executor  # noqa: E402
from fourtex.cli.main import main  # noqa: E402
from fourtex.io.images import write_image  # noqa: E402

TIMING = {"seconds", "timings"}


@pytest.fixture(scope="module")
def cluster():
    for name in ("distributed", "distributed.nanny", "distributed.worker", "distributed.scheduler"):
        logging.getLogger(name).setLevel(logging.ERROR)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None, protocol="tcp") as c:
        yield c


@pytest.fixture(scope="module")
def textures(tmp_path_factory):
    src = tmp_path_factory.mktemp("dask_in")
    rng = np.random.default_rng(7)
    for i in range(8):
        write_image(src / f"t{i}.png", rng.random((160 + 8 * i, 192, 3)))
    return src


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def rows_without_timings(report, out):
    rows = json.loads(Path(report).read_text())["textures"]
    return [{k: (v.replace(str(out), "OUT") if isinstance(v, str) else v) for k, v in r.items() if k not in TIMING}
            for r in rows]


def temporaries(out):
    return [p for p in Path(out).rglob(".*") if ".tmp" in p.name or p.name.endswith(".old")]


def test_dask_bundles_and_rows_match_the_local_executor(cluster, textures, tmp_path):
    local, dask = tmp_path / "local", tmp_path / "dask"
    r = run("preprocess", textures, "-o", local, "-j", "2", "--report", tmp_path / "local.json")
    assert r.exit_code == 0, r.output
    r = run("preprocess", textures, "-o", dask, "--executor", "dask", "--scheduler", cluster.scheduler_address,
            "--report", tmp_path / "dask.json")
    assert r.exit_code == 0, r.output
    assert rows_without_timings(tmp_path / "dask.json", dask) == rows_without_timings(tmp_path / "local.json", local)
    for b in sorted(local.glob("*.ftex")):
        a, d = load_bundle(b), load_bundle(dask / b.name)
        for la, ld in zip(a.levels, d.levels, strict=True):
            np.testing.assert_array_equal(la, ld)
        for name in ("kx", "ky", "coef", "count"):
            np.testing.assert_array_equal(getattr(a.sets, name), getattr(d.sets, name))
        assert a.manifest == d.manifest
    doc = json.loads((tmp_path / "dask.json").read_text())
    assert doc["executor"] == "dask" and doc["summary"]["ok"] == 8


def test_a_worker_killed_mid_batch_loses_nothing(cluster, textures, tmp_path):
    client = distributed.Client(cluster.scheduler_address, set_as_default=False)
    try:
        pids = client.run(os.getpid)
    finally:
        client.close()
    out, rep = tmp_path / "out", tmp_path / "r.json"
    at_kill = []

    def kill_when_the_first_bundle_appears():
        end = time.monotonic() + 300
        while not list(out.glob("*.ftex/manifest.json")) and time.monotonic() < end:
            time.sleep(0.005)
        os.kill(next(iter(pids.values())), signal.SIGKILL)
        at_kill.append(len(list(out.glob("*.ftex/manifest.json"))))

    killer = threading.Thread(target=kill_when_the_first_bundle_appears, daemon=True)
    killer.start()
    r = run("preprocess", textures, "-o", out, "--executor", "dask", "--scheduler", cluster.scheduler_address,
            "--report", rep)
    killer.join(timeout=60)
    assert r.exit_code == 0, r.output
    assert at_kill and at_kill[0] < 8  # the worker died mid-batch
    assert json.loads(rep.read_text())["summary"]["ok"] == 8
    assert sorted(p.name for p in out.glob("*.ftex")) == [f"t{i}.ftex" for i in range(8)]
    for b in out.glob("*.ftex"):
        load_bundle(b)
    assert run("verify", out).exit_code == 0
    assert temporaries(out) == []
    # an incremental rerun skips everything
    r = run("preprocess", textures, "-o", out, "--executor", "dask", "--scheduler", cluster.scheduler_address,
            "--report", rep)
    assert r.exit_code == 0, r.output
    assert json.loads(rep.read_text())["summary"]["skipped"] == 8


def test_workers_that_cannot_see_the_output_fail_up_front(tmp_path):
    probe = tmp_path / "probe"
    probe.write_text("token")
    assert dask_executor.probe_worker(str(probe), "token", None)["sees_output"]
    assert not dask_executor.probe_worker(str(tmp_path / "elsewhere"), "token", None)["sees_output"]
    assert not dask_executor.probe_worker(str(probe), "token", str(tmp_path / "gone.png"))["sees_source"]


def test_usage_errors(tmp_path, monkeypatch):
    write_image(tmp_path / "a.png", np.zeros((4, 4, 3)))
    r = run("preprocess", tmp_path / "a.png", "-o", tmp_path / "o", "--executor", "dask")
    assert r.exit_code == 2 and "--scheduler" in r.output
    r = run("preprocess", tmp_path / "a.png", "-o", tmp_path / "o", "--scheduler", "tcp://127.0.0.1:9")
    assert r.exit_code == 2 and "--executor dask" in r.output
    monkeypatch.setattr(dask_executor, "CONNECT_TIMEOUT", 1)
    r = run("preprocess", tmp_path / "a.png", "-o", tmp_path / "o", "--executor", "dask",
            "--scheduler", "tcp://127.0.0.1:9")  # nothing listens on the discard port
    assert r.exit_code == 2 and "cannot use the Dask cluster" in r.output
    assert not (tmp_path / "o" / "a.ftex").exists()


def test_threads_per_task_share_each_machine_among_its_worker_threads():
    answers = {"a": {"host": "h1", "cores": 2}, "b": {"host": "h1", "cores": 2}, "c": {"host": "h2", "cores": 16}}
    assert dask_executor.host_threads(answers, {"a": 1, "b": 1, "c": 4}) == {"a": 1, "b": 1, "c": 4}
    assert dask_executor.host_threads({"a": {"host": "h", "cores": 2}}, {"a": 8}) == {"a": 1}  # never below 1


def test_a_stop_cancels_the_waiting_tasks_and_finishes_the_running_ones(cluster, tmp_path):
    from fourtex.batch.discover import Task
    from helpers import hold_job

    release, never = tmp_path / "release", tmp_path / "never"
    items = [Task(str(release if i < 2 else never), str(i)) for i in range(8)]
    ex = dask_executor.DaskExecutor(scheduler=cluster.scheduler_address)
    stop = threading.Event()

    def stop_then_release():
        end = time.monotonic() + 120
        while time.monotonic() < end and sum(map(len, ex.client.run(dask_executor._executing).values())) < 2:
            time.sleep(0.05)
        stop.set()  # both workers hold items 0 and 1; items 2 and 3 wait behind them
        time.sleep(1.0)
        release.touch()

    try:
        ex.start(8)
        helper = threading.Thread(target=stop_then_release, daemon=True)
        helper.start()
        out = ex.run(hold_job, items, on_crash=lambda item, msg: {"status": "failed", "error": msg}, stop=stop)
        helper.join(timeout=60)
    finally:
        never.touch()  # frees anything that started by mistake
        ex.close()
    assert [os.path.basename(r[0]["value"]) for r in out[:2]] == ["0", "1"]
    assert out[2:] == [None] * 6


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_refused_scheduler_fails_at_once_and_a_silent_one_after_connect_timeout(tmp_path):
    """Issue 22: a stopped scheduler on loopback waited 30 s before exit 2."""
    import socket

    write_image(tmp_path / "a.png", np.zeros((4, 4, 3)))
    t = time.perf_counter()
    r = run("preprocess", tmp_path / "a.png", "-o", tmp_path / "o", "--executor", "dask",
            "--scheduler", f"tcp://127.0.0.1:{_free_port()}")
    assert r.exit_code == 2 and "connection refused: no scheduler listens there" in r.output
    assert time.perf_counter() - t < 3  # no retries until a timeout
    with socket.socket() as silent:  # accepts connections (the kernel does) and never says a word
        silent.bind(("127.0.0.1", 0))
        silent.listen(8)
        t = time.perf_counter()
        r = run("preprocess", tmp_path / "a.png", "-o", tmp_path / "o", "--executor", "dask",
                "--scheduler", f"tcp://127.0.0.1:{silent.getsockname()[1]}", "--connect-timeout", "1")
        took = time.perf_counter() - t
    assert r.exit_code == 2 and "cannot use the Dask cluster" in r.output, r.output
    assert 1 <= took < 5, took
    assert not (tmp_path / "o" / "a.ftex").exists()


@pytest.mark.parametrize("args, message", [
    (["--connect-timeout", "2"], "--connect-timeout needs --executor dask"),
    (["--executor", "dask", "--scheduler", "tcp://127.0.0.1:9", "--connect-timeout", "0"], "--connect-timeout"),
    (["--executor", "dask", "--scheduler", "tcp://127.0.0.1:9", "--connect-timeout", "1e9"], "--connect-timeout"),
])
def test_connect_timeout_usage_errors(tmp_path, args, message):
    write_image(tmp_path / "a.png", np.zeros((4, 4, 3)))
    r = run("preprocess", tmp_path / "a.png", "-o", tmp_path / "o", *args)
    assert r.exit_code == 2 and message in r.output, r.output
