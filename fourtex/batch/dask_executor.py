"""The Dask executor: one task per texture on an existing Dask cluster (optional extra ``fourtex[dask]``).

``fourtex preprocess DIR -o OUT --executor dask --scheduler tcp://HOST:PORT`` connects to a
running ``dask scheduler`` and its ``dask worker`` processes (docs/batch.md shows how to
start them). The workers must see the same file system as this machine, at the same
paths: they read the sources and write the outputs themselves, with the same atomic
writes, so a killed worker leaves no partial output (its temporary is removed at the
end of the run). Before any work every worker is asked to read a probe file written into
OUT and to report its fourtex version; a worker that cannot see it (no shared file
system) or runs another fourtex fails the run up front.

Scheduling: one task per texture, two per worker thread in flight -- the one running and
the next, already waiting on the worker, so no thread idles through the round trip to
this machine between textures (issue 21: that idling, and two threads per task on a
worker that shares its machine's cores with other workers, cost +25% per texture). A
stop (Ctrl-C, SIGTERM) cancels the waiting tasks and waits only for the textures in
progress. (The job's options travel with every task: 300 bytes pickled. Scattering them
once would save nothing measurable and tie every task to data a restarted cluster loses.)
Each task gets the worker machine's cores divided among all the worker threads on that
machine. A task whose worker dies is rescheduled by Dask itself (up to its
``allowed-failures``); a task that raises is retried once (``retries=1``). Rows are
identical to the local executor's but for their timings.
"""

from __future__ import annotations

import asyncio
import os
import queue
import socket
import uuid
from dataclasses import replace
from pathlib import Path

import distributed
from distributed import Client, get_worker
from distributed.comm import connect
from distributed.comm.addressing import parse_address, parse_host_port
from distributed.comm.registry import get_backend

from fourtex import __version__
from fourtex.batch.allocator import tune_allocator
from fourtex.batch.executors import ExecutorUnavailable

#: Seconds to wait for the scheduler to answer, unless ``--connect-timeout`` says otherwise (a
#: refused connection fails at once whatever it is: see :func:`probe_scheduler`).
CONNECT_TIMEOUT = 5
#: Seconds to wait for the cluster's first worker once the scheduler answered.
WORKERS_TIMEOUT = 30
#: Seconds between looks at the stop flags while tasks run.
POLL = 0.2
#: Tasks in flight per worker thread: the running one and the next.
DEPTH = 2


def _worker_threads(threads: dict | None = None) -> int:
    """Threads one task may use: ``threads`` (per worker address, from :func:`host_threads`), or the
    worker's cores shared among its own task slots (a worker that joined after the probe)."""
    try:
        worker = get_worker()
    except ValueError:
        return 1
    if threads and worker.address in threads:
        return threads[worker.address]
    return max(1, (os.cpu_count() or 1) // max(1, worker.state.nthreads))


def run_on_worker(job, task, threads: dict | None = None):
    """What one Dask task runs: ``job(task, threads)`` on the worker (its allocator tuned first, once)."""
    tune_allocator()
    return job(task, _worker_threads(threads))


def check_address(address: str) -> None:
    """ValueError (a usage error) unless ``address`` is a scheduler address Dask can parse: a known scheme and,
    for TCP and TLS, ``HOST:PORT`` with a port in 1..65535.

    Checked before any connection: a malformed ``--scheduler 'http://[::1'`` got the
    right message, then a 60 s wait and a traceback from the half-built Client at exit.
    """
    try:
        scheme, loc = parse_address(address)
        get_backend(scheme)
        if scheme in ("tcp", "tls"):
            _, port = parse_host_port(loc)
            if not 1 <= int(port) <= 65535:
                raise ValueError(f"port {port} is not in 1..65535")
    except ValueError as e:
        raise ValueError(f"--scheduler {address!r}: {e} (expected tcp://HOST:PORT)") from None


async def _handshake(address: str, timeout: float) -> None:
    # Bounded as a whole: Dask's connect bounds its retries by ``timeout`` but not its handshake,
    # so a listener that accepts and never answers held the run for ever.
    comm = await asyncio.wait_for(connect(address, timeout=timeout), timeout)
    await comm.close()


def _refused(address: str, timeout: float) -> str | None:
    """For ``tcp://`` addresses, one plain TCP connection: the reason when it is refused or the host is unknown.

    Dask's ``connect`` retries a refused connection until its timeout (a stopped scheduler
    on loopback cost 30 s before exit 2); the kernel's answer is immediate.
    """
    scheme, loc = parse_address(address)
    if scheme != "tcp":
        return None
    host, port = parse_host_port(loc)
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except ConnectionRefusedError:
        return "connection refused: no scheduler listens there"
    except socket.gaierror as e:
        return f"unknown host ({e.strerror or e})"
    except OSError:  # a timeout or an unreachable network: Dask's own connect says it, within the timeout
        return None
    return None


def probe_scheduler(address: str, timeout: float | None = None) -> None:
    """One Dask handshake with ``address`` before a Client is made.

    Raises
    ------
    ExecutorUnavailable
        The connection is refused (at once), nothing answers within ``timeout`` seconds
        (default :data:`CONNECT_TIMEOUT`), or what answers does not speak Dask's protocol:
        an HTTP server's bytes read as a message length asked for 3.07 EiB, which Dask's
        client retried for 60 s and then reported as a traceback.
    """
    timeout = CONNECT_TIMEOUT if timeout is None else timeout
    why = _refused(address, timeout)
    if why:
        raise ExecutorUnavailable(f"cannot use the Dask cluster: {why}", address)
    try:
        asyncio.run(_handshake(address, timeout))
    except (OSError, TimeoutError) as e:
        raise ExecutorUnavailable(f"cannot use the Dask cluster: the scheduler does not answer ({e})",
                                  address) from None
    except MemoryError:
        raise ExecutorUnavailable("cannot use the Dask cluster: something answers at this address, but not as a "
                                  "Dask scheduler (its first bytes announced an impossible message size)",
                                  address) from None
    except Exception:  # noqa: BLE001 - decoding errors: whatever else a non-Dask answer causes
        raise ExecutorUnavailable("cannot use the Dask cluster: something answers at this address, but not as a "
                                  "Dask scheduler (its first bytes are not Dask's protocol)", address) from None


def probe_worker(probe: str, token: str, source: str | None) -> dict:
    """Runs on every worker before a batch: can it see the output folder (and a source)? Its host and cores."""
    try:
        sees = Path(probe).read_text() == token
    except OSError:
        sees = False
    try:
        cores = len(os.sched_getaffinity(0)) or 1
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    return {"sees_output": sees, "sees_source": source is None or os.path.isfile(source),
            "fourtex": __version__, "host": socket.gethostname(), "cores": cores}


def host_threads(answers: dict, nthreads: dict) -> dict:
    """Threads per task, per worker address: its machine's cores over all worker threads on that machine.

    ``answers``: :func:`probe_worker` per worker address; ``nthreads``: Dask's threads per worker.
    """
    per_host: dict = {}
    for w, a in answers.items():
        per_host[a["host"]] = per_host.get(a["host"], 0) + nthreads.get(w, 1)
    return {w: max(1, a["cores"] // max(1, per_host[a["host"]])) for w, a in answers.items()}


class DaskExecutor:
    """Tasks on a Dask cluster (interface in :mod:`fourtex.batch.executors`).

    Parameters
    ----------
    jobs : int, optional
        Tasks in flight at once (default: the cluster's worker threads).
    scheduler : str
        The scheduler's address, ``tcp://HOST:PORT``.
    """

    name = "dask"

    def __init__(self, *, jobs: int | None = None, scheduler: str | None = None, connect_timeout: float | None = None):
        if not scheduler:
            raise ValueError("--executor dask needs --scheduler tcp://HOST:PORT (a running `dask scheduler`)")
        check_address(scheduler)
        if connect_timeout is not None and not 0 < connect_timeout <= 3600:
            raise ValueError(f"--connect-timeout must be in (0, 3600] seconds, got {connect_timeout}")
        self.scheduler = scheduler
        self.connect_timeout = connect_timeout
        self.jobs = jobs
        self.client: Client | None = None
        self._checked: set = set()
        self._run_id = uuid.uuid4().hex[:12]
        self._threads: dict = {}

    def _connect(self) -> Client:
        if self.client is None:
            timeout = CONNECT_TIMEOUT if self.connect_timeout is None else self.connect_timeout
            probe_scheduler(self.scheduler, timeout)  # fails in seconds, and leaves no half-built Client behind
            try:
                self.client = Client(self.scheduler, timeout=timeout, set_as_default=False)
                self.client.wait_for_workers(1, timeout=WORKERS_TIMEOUT)
            except (OSError, TimeoutError, distributed.TimeoutError) as e:
                if self.client is not None:
                    self.client.close()
                    self.client = None
                raise ExecutorUnavailable(f"cannot use the Dask cluster ({type(e).__name__}: {e})",
                                          self.scheduler) from None
        return self.client

    def start(self, count: int, out_dir=None, source: str | None = None) -> None:
        client = self._connect()
        if out_dir is None or str(out_dir) in self._checked:
            return
        out = Path(out_dir).resolve()
        out.mkdir(parents=True, exist_ok=True)
        token = uuid.uuid4().hex
        probe = out / f".fourtex-probe.{token[:8]}.tmp"
        probe.write_text(token)
        try:
            answers = client.run(probe_worker, str(probe), token, source)
        finally:
            probe.unlink(missing_ok=True)
        blind = [f"{w} ({a['host']})" for w, a in answers.items() if not a["sees_output"]]
        if blind:
            raise ExecutorUnavailable(f"Dask workers cannot see the output folder {out}: {', '.join(blind)}; "
                               f"the workers must share this machine's file system at the same paths (docs/batch.md)",
                               self.scheduler)
        versions = {w: a["fourtex"] for w, a in answers.items() if a["fourtex"] != __version__}
        if versions:
            raise ExecutorUnavailable(f"Dask workers run another fourtex than this {__version__}: "
                               + ", ".join(f"{w} has {v}" for w, v in versions.items()), self.scheduler)
        self._threads = host_threads(answers, client.nthreads())
        self._checked.add(str(out_dir))

    def run(self, job, items: list, *, progress=None, on_crash=None, stop=None, hard_stop=None) -> list:
        if not items:
            return []
        client = self._connect()
        results: list = [None] * len(items)
        slots = self.jobs or max(1, sum(client.nthreads().values()))
        depth = slots if self.jobs else DEPTH * slots  # -j caps the textures at once: no prefetch then
        tasks = [replace(t, source=os.path.abspath(t.source), output=os.path.abspath(t.output)) for t in items]
        pending: dict = {}  # key -> (future, index)
        finished: queue.Queue = queue.Queue()  # futures, put by Dask's callback thread when done
        nxt = 0

        def submit(i):
            fut = client.submit(run_on_worker, job, tasks[i], self._threads,
                                key=f"fourtex-{getattr(job, 'name', 'job')}-{self._run_id}-{i}", retries=1, pure=False)
            pending[fut.key] = (fut, i)
            fut.add_done_callback(finished.put)

        while True:
            stopping = stop is not None and stop.is_set()
            if stopping:
                self._cancel_waiting(client, pending)
            while not stopping and nxt < len(items) and len(pending) < depth:
                submit(nxt)
                nxt += 1
            if not pending:
                break
            if hard_stop is not None and hard_stop.is_set():
                client.cancel([f for f, _ in pending.values()])
                break
            try:
                fut = finished.get(timeout=POLL)
            except queue.Empty:
                continue
            if fut.key not in pending:
                continue
            i = pending.pop(fut.key)[1]
            if fut.status == "finished":
                row = fut.result()
            elif fut.status == "cancelled":
                continue
            else:
                exc = fut.exception()
                why = ("its worker died while processing it, too often" if type(exc).__name__ == "KilledWorker"
                       else f"task raised {type(exc).__name__}: {exc}")
                row = on_crash(items[i], f"{why} (Dask)")
            results[i] = (row, 1)
            if progress:
                progress(i, row, 1)
        return results

    @staticmethod
    def _cancel_waiting(client, pending: dict) -> None:
        """Cancel the tasks that have not started (a stop finishes only the textures in progress)."""
        if not pending:
            return
        running = set()
        for keys in client.run(_executing).values():
            running.update(keys)
        waiting = [k for k, (fut, _) in pending.items() if k not in running and not fut.done()]
        if waiting:
            client.cancel([pending[k][0] for k in waiting])
            for k in waiting:
                del pending[k]

    def close(self, kill: bool = False) -> None:
        """Disconnect; tasks already running on workers finish there (Dask cannot stop them)."""
        if self.client is not None:
            self.client.close()
            self.client = None


def _executing(dask_worker=None) -> list:
    """On a worker: the keys of the tasks it is running (not those waiting for a thread)."""
    return [ts.key for ts in dask_worker.state.executing]
