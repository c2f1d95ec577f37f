"""Worker processes that die with their parent.

A worker whose parent is gone must stop at once: it would otherwise go on writing
outputs nobody waits for (and hold memory a render farm wants back). On Linux the
kernel does it: ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` kills the worker the moment the
parent *thread* that started it exits (the pool is started from the main thread, which
lives as long as the batch). Elsewhere, or if ``prctl`` is unavailable, a watchdog
thread polls the parent's pid and exits when it changes (the orphan is re-parented).
The watchdog also runs on Linux, as a second line of defence.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time

PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
#: Seconds between the watchdog's looks at the parent pid.
WATCHDOG_INTERVAL = 0.5


def _set_pdeathsig(sig: int) -> bool:
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch(parent_pid: int, interval: float) -> None:
    while True:
        time.sleep(interval)  # a poll, not a synchronisation: nothing to wait on portably
        if os.getppid() != parent_pid:
            os._exit(1)


def die_with_parent(parent_pid: int, *, use_prctl: bool = True, interval: float = WATCHDOG_INTERVAL) -> str:
    """Make this process exit when ``parent_pid`` (its parent) dies; returns the mechanism.

    Returns ``"pdeathsig"`` when the kernel will kill it, else ``"watchdog"``. Either
    way a daemon thread watches the parent pid; a parent already gone exits now.
    """
    mechanism = "pdeathsig" if use_prctl and _set_pdeathsig(signal.SIGKILL) else "watchdog"
    if os.getppid() != parent_pid:  # died before prctl took effect
        os._exit(1)
    threading.Thread(target=_watch, args=(parent_pid, interval), name="fourtex-parent-watchdog",
                     daemon=True).start()
    return mechanism
