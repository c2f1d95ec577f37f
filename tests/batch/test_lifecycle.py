"""Workers die with their parent: the kernel's PR_SET_PDEATHSIG, and the portable watchdog alone."""

import os
import signal
import subprocess
import sys
import time

import psutil
import pytest

# A "parent" that starts a "worker" and reports the worker's pid; the worker arms
# die_with_parent and then waits forever (it must not outlive the parent).
PARENT = """
import subprocess, sys
worker = subprocess.Popen([sys.executable, "-c", sys.argv[1], sys.argv[2]])
print(worker.pid, flush=True)
worker.wait()
"""
WORKER = """
import os, sys, threading
from fourtex.batch.lifecycle import die_with_parent
mechanism = die_with_parent(os.getppid(), use_prctl=sys.argv[1] == "prctl", interval=0.05)
ready = os.environ["FOURTEX_TEST_READY"]
with open(ready + ".part", "w") as f:
    f.write(mechanism)
os.rename(ready + ".part", ready)
threading.Event().wait()
"""


@pytest.mark.parametrize("how", ["prctl", "watchdog"])
def test_worker_dies_with_its_parent(tmp_path, how):
    if how == "prctl" and not sys.platform.startswith("linux"):
        pytest.skip("PR_SET_PDEATHSIG is Linux only")
    ready = tmp_path / "ready"
    env = {**os.environ, "FOURTEX_TEST_READY": str(ready)}
    parent = subprocess.Popen([sys.executable, "-c", PARENT, WORKER, how], stdout=subprocess.PIPE, text=True, env=env)
    worker = psutil.Process(int(parent.stdout.readline()))
    end = time.monotonic() + 120
    while not ready.exists() and time.monotonic() < end:  # wait for the worker to arm itself
        time.sleep(0.02)
    assert ready.read_text() == ("pdeathsig" if how == "prctl" else "watchdog")
    parent.send_signal(signal.SIGKILL)
    parent.wait(timeout=30)
    gone, alive = psutil.wait_procs([worker], timeout=30)
    assert alive == [], "the worker outlived its parent"
