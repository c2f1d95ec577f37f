"""The local executor's threads: item order, a job that raises, stop flags, and bundles identical to the process
pool's."""

import hashlib
import threading
import time
from pathlib import Path

import numpy as np

from fourtex.batch.discover import discover
from fourtex.batch.engine import run_batch
from fourtex.batch.executors import EXECUTORS, LocalExecutor, ProcessExecutor
from fourtex.batch.incremental import bundle_identity, plan_bundle
from fourtex.batch.job import Job
from fourtex.batch.thread_pool import ThreadPool
from fourtex.core.params import PreprocessParams
from fourtex.io.images import write_image


def crashed(item, message):
    return {"status": "failed", "value": item["value"], "error": message}


def thread_job(item, threads):
    """Records the thread it ran on; ``raise``: a bug; ``hold``: waits for the event."""
    if item.get("hold") is not None:
        item["hold"].wait(60)
    if item.get("raise"):
        raise RuntimeError("a bug in the job")
    time.sleep(item.get("sleep", 0.0))
    return {"status": "ok", "value": item["value"], "thread": threading.current_thread().name, "threads": threads}


def test_results_in_item_order_on_every_thread():
    out = ThreadPool(3, 2).run(thread_job, [{"value": i, "sleep": 0.02} for i in range(9)], on_crash=crashed)
    assert [r["value"] for r, _ in out] == list(range(9)) and {a for _, a in out} == {1}
    assert len({r["thread"] for r, _ in out}) == 3 and {r["threads"] for r, _ in out} == {2}
    assert all(r["thread"] != threading.current_thread().name for r, _ in out)


def test_a_job_that_raises_fails_its_texture_alone():
    items = [{"value": i} for i in range(6)]
    items[2]["raise"] = True
    seen = []
    out = ThreadPool(2, 1).run(thread_job, items, on_crash=crashed, progress=lambda i, r, a: seen.append(i))
    assert [r["status"] for r, _ in out] == ["ok", "ok", "failed", "ok", "ok", "ok"]
    assert "job raised RuntimeError: a bug in the job" in out[2][0]["error"]
    assert "Traceback" in out[2][0]["error"]  # the bug is reported with its trace
    assert sorted(seen) == list(range(6))  # progress for every item, in the calling thread's order of arrival


def test_stop_finishes_the_running_jobs_and_starts_no_more():
    stop, second = threading.Event(), threading.Event()

    def job(item, threads):
        if item["value"] == 0:
            assert second.wait(60)
            stop.set()  # as a signal would, while the other thread holds item 1
        if item["value"] == 1:
            second.set()
            time.sleep(0.2)
        return thread_job(item, threads)

    out = ThreadPool(2, 1).run(job, [{"value": i} for i in range(8)], on_crash=crashed, stop=stop)
    assert [r[0]["status"] for r in out[:2]] == ["ok", "ok"]  # the job in progress finishes
    assert out[2:] == [None] * 6


def test_hard_stop_abandons_jobs_in_progress():
    stop, hard, never = threading.Event(), threading.Event(), threading.Event()
    threading.Timer(0.2, lambda: (stop.set(), hard.set())).start()
    t0 = time.monotonic()
    out = ThreadPool(2, 1).run(thread_job, [{"value": i, "hold": never} for i in range(4)], on_crash=crashed,
                               stop=stop, hard_stop=hard)
    assert out == [None] * 4 and time.monotonic() - t0 < 30
    never.set()  # let the abandoned daemon threads end


def test_executor_names():
    assert EXECUTORS.get("local") is LocalExecutor and EXECUTORS.get("processes") is ProcessExecutor
    assert set(EXECUTORS.names()) >= {"local", "processes", "dask"}


def _tree_digest(out: Path) -> dict:
    return {str(p.relative_to(out)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(out.rglob("*")) if p.is_file() and p.name != "report.json"}


def test_threads_write_the_bundles_the_process_pool_writes(tmp_path, rng):
    src = tmp_path / "in"
    src.mkdir()
    for i, shape in enumerate([(64, 64, 3), (48, 80, 1), (33, 65, 4), (64, 32, 3), (96, 96, 2)]):
        write_image(src / f"t{i}.png", rng.random(shape) if shape[2] != 2 else rng.random(shape[:2]),
                    dtype="uint8" if shape[2] != 4 else "uint16")
    np.save(tmp_path / "unused.npy", np.zeros(1))
    p = PreprocessParams()
    ident = bundle_identity(p, colorspace="auto", normal_map=False, sbm=None, compression="zip:1")
    digests = {}
    for executor in ("local", "processes"):
        out = tmp_path / executor
        tasks = discover([src], out)
        res = run_batch("preprocess", tasks, Job("preprocess", {"params": p.to_dict()}),
                        lambda t, force: plan_bundle(t, ident, force=force), jobs=2, executor=executor)
        assert res.counts["ok"] == 5, res.rows
        digests[executor] = _tree_digest(out)
    # three files each, plus the residual file of the four 8-bit (sRGB) ones; the 16-bit one has none
    assert len(digests["local"]) == 5 * 3 + sum(k.endswith("mip_residual.exr") for k in digests["local"])
    assert sum(k.endswith("mip_residual.exr") for k in digests["local"]) == 4
    assert digests["local"] == digests["processes"]


def test_several_jobs_start_the_largest_texture_first_and_rows_keep_their_order(tmp_path, rng, monkeypatch):
    # the longest processing time rule: with 2 jobs, texels x channels decide (b 12,288, d 6,400, then
    # c and e 256 each, in their order, then a 192); an unreadable file weighs its bytes (f: 1,800); one
    # job keeps the given order; the report stays in task order
    src = tmp_path / "in"
    src.mkdir()
    shapes = {"a": (8, 8, 3), "b": (64, 64, 3), "c": (16, 16, 1), "d": (40, 40, 4), "e": (16, 16, 1)}
    for name, shape in shapes.items():
        write_image(src / f"{name}.png", rng.random(shape), dtype="uint8")
    (src / "f.png").write_bytes(b"not a png" * 200)
    handed = []
    run = LocalExecutor.run

    def recording_run(self, job, items, **kw):  # the order the executor is given (its threads take it in turn)
        handed.append([Path(t.source).stem for t in items])
        return run(self, job, items, **kw)

    def job(task, threads):
        Path(task.output).mkdir(parents=True, exist_ok=True)
        return {"status": "ok"}

    monkeypatch.setattr(LocalExecutor, "run", recording_run)
    for jobs, order in ((2, ["b", "d", "f", "c", "e", "a"]), (1, ["a", "b", "c", "d", "e", "f"])):
        handed.clear()
        tasks = sorted(discover([src], tmp_path / f"out{jobs}"), key=lambda t: t.source)
        res = run_batch("preprocess", tasks, job, lambda t, force: plan_bundle(t, {}, force=True), jobs=jobs)
        assert handed == [order], jobs
        assert [Path(r["source"]).stem for r in res.rows] == list("abcdef")
        assert [r["status"] for r in res.rows] == ["ok"] * 6
