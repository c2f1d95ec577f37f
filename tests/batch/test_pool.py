"""The local executor's process pool: retries on a fresh worker, stop flags, jobs that raise."""

import os
import threading

import pytest

from fourtex.batch.executors import EXECUTORS, LocalExecutor, run_local
from fourtex.batch.pool import ProcessPool
from helpers import pool_job


def crashed(item, message):
    return {"status": "failed", "value": item["value"], "error": message}


def run(items, *, workers=2, **kw):
    pool = ProcessPool(workers, 1)
    try:
        return pool.run(pool_job, items, on_crash=crashed, **kw)
    finally:
        pool.close()


def test_results_in_item_order_one_attempt_each():
    out = run([{"value": i} for i in range(7)])
    assert [r["value"] for r, _ in out] == list(range(7))
    assert [a for _, a in out] == [1] * 7
    assert len({r["pid"] for r, _ in out}) == 2  # both workers took part


def test_a_worker_killed_mid_job_is_replaced_and_the_job_retried_once_on_a_fresh_worker(tmp_path):
    items = [{"value": i} for i in range(6)]
    items[2] = {"value": 2, "die": "once", "marker": str(tmp_path / "died")}
    seen_pids = []
    out = run(items, progress=lambda i, r, a: seen_pids.append(r.get("pid")))
    assert [r["status"] for r, _ in out] == ["ok"] * 6
    assert [a for _, a in out] == [1, 1, 2, 1, 1, 1]
    assert (tmp_path / "died").exists()
    retried_pid = out[2][0]["pid"]
    # the retry ran on a worker spawned after the death, which had run nothing before it
    first_by_pid = {}
    for k, pid in enumerate(seen_pids):
        first_by_pid.setdefault(pid, k)
    assert seen_pids.index(retried_pid) == first_by_pid[retried_pid]


def test_a_job_that_kills_every_worker_fails_alone():
    items = [{"value": i} for i in range(5)]
    items[1] = {"value": 1, "die": "always"}
    out = run(items)
    assert [r["status"] for r, _ in out] == ["ok", "failed", "ok", "ok", "ok"]
    assert out[1][1] == 2 and "died 2 times" in out[1][0]["error"] and "SIGKILL" in out[1][0]["error"]


def test_a_job_that_raises_gives_the_crash_row():
    out = run([{"value": 0}, {"value": 1, "raise": True}])
    assert out[0][0]["status"] == "ok"
    assert out[1][0]["status"] == "failed" and "RuntimeError: a bug in the job" in out[1][0]["error"]


def test_stop_finishes_the_running_jobs_and_starts_no_more():
    stop = threading.Event()
    out = run([{"value": i} for i in range(8)], progress=lambda i, r, a: stop.set(), stop=stop)
    # the first result stops the batch; the job the other worker holds still finishes
    assert all(r is not None and r[0]["status"] == "ok" for r in out[:2])
    assert out[2:] == [None] * 6


def test_hard_stop_kills_the_workers(tmp_path):
    stop, hard = threading.Event(), threading.Event()
    stop.set()
    hard.set()
    pool = ProcessPool(2, 1)
    pool.start()
    pids = pool.pids
    out = pool.run(pool_job, [{"value": i, "hold": str(tmp_path / "never")} for i in range(4)],
                   on_crash=crashed, stop=stop, hard_stop=hard)
    assert out == [None] * 4 and pool.pids == []
    assert len(pids) == 2


def test_local_executor_runs_in_this_process_for_one_job():
    ex = LocalExecutor(jobs=1)
    out = ex.run(pool_job, [{"value": 5}], on_crash=crashed)
    ex.close()
    assert out == [({"status": "ok", "value": 5, "pid": os.getpid(), "threads": out[0][0]["threads"]}, 1)]


def test_registry_and_run_local():
    assert EXECUTORS.get("local") is LocalExecutor
    assert "dask" in EXECUTORS.names()
    assert [r["value"] for r in run_local(pool_job, [{"value": i} for i in range(3)], jobs=2)] == [0, 1, 2]
    with pytest.raises(ValueError, match="--executor dask"):
        LocalExecutor(scheduler="tcp://127.0.0.1:1")
