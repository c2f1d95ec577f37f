"""The C allocator of a process that runs batch jobs: freed texture memory is kept for the next texture.

A pre-processing job allocates and frees arrays of a whole texture's size, stage after
stage (a 1024x1024 RGB level in float64 is 25 MB). With glibc's defaults many of them
come from a fresh ``mmap`` and go back to the kernel when freed (its threshold adapts only
to sizes it has seen freed), so the next stage faults every page in again, zero-filled;
and each job thread gets its own arena, whose freed memory is trimmed early. On this
project's 2-core benchmark host that was 90,000-105,000 page faults and 0.4-1.1 s of
system time for a batch of eight 1024x1024 textures, against 29,000-36,000 faults and
0.2-0.5 s with the settings below (wall 2.3-2.8 s -> 1.9-2.2 s, alternating;
docs/choices.md, "Issue 21: the allocator of a batch, and the write on two threads").

:func:`tune_allocator` sets them for the process it runs in, once, for the rest of its
life: arrays up to 32 MB (glibc's largest mmap threshold) come from the heap, the top of the
heap goes back to the kernel only beyond 256 MB free, the heap grows 64 MB at a time, and
threads that have no arena yet get no new one: they share those that exist (the main one,
in a batch whose job threads start after it; the jobs' large blocks are reused across
threads; the GIL already serialises most small allocations). Memory freed below a block
still in use stays mapped whatever the settings, as in any glibc heap; here that can be
more, since arrays below 32 MB no longer go back to the kernel one by one. It changes no
result, only where memory comes from.

Called by the batch engine before the job threads start, by every process-pool worker and
on a Dask worker before its first fourtex job (there it also overrides the Dask nanny's
``MALLOC_TRIM_THRESHOLD_``, for the worker's life); never on import (a program that imports
fourtex keeps its allocator as it was). ``FOURTEX_MALLOC=default`` in the environment
leaves the allocator alone (a shared Dask cluster, a memory-tight machine), as does a C
library other than glibc's.
"""

from __future__ import annotations

import ctypes
import os
import sys
import threading

#: ``mallopt`` parameters (glibc's malloc.h) and the values set.
M_TRIM_THRESHOLD, M_TOP_PAD, M_MMAP_THRESHOLD, M_ARENA_MAX = -1, -2, -3, -8
SETTINGS = ((M_MMAP_THRESHOLD, 32 << 20), (M_TRIM_THRESHOLD, 256 << 20), (M_TOP_PAD, 64 << 20), (M_ARENA_MAX, 1))

#: The environment variable that keeps glibc's defaults (``FOURTEX_MALLOC=default``).
ENV = "FOURTEX_MALLOC"

_LOCK = threading.Lock()
_STATE = {"tuned": None}


def tune_allocator() -> bool:
    """Set :data:`SETTINGS` with glibc's ``mallopt`` (once per process); True when all are in force.

    False where ``FOURTEX_MALLOC=default`` asks for glibc's defaults, or the C library is
    not glibc (macOS, Windows, musl): nothing is changed. False too when glibc refuses a
    setting (a 32-bit build refuses the 32 MB threshold); the others are still set.
    """
    with _LOCK:
        if _STATE["tuned"] is None:
            _STATE["tuned"] = _tune()
        return _STATE["tuned"]


def _tune() -> bool:
    if os.environ.get(ENV, "").strip().lower() == "default" or not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None)
        mallopt = libc.mallopt
        libc.gnu_get_libc_version  # noqa: B018 - glibc's own symbol: musl has mallopt but not these settings
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    done = [mallopt(param, value) == 1 for param, value in SETTINGS]  # every one, whatever the others gave
    return all(done)
