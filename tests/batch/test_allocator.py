"""The batch's allocator settings (fourtex.batch.allocator): freed texture memory is reused."""

import os
import subprocess
import sys

import pytest

from fourtex.batch import allocator

GLIBC = "CS_GNU_LIBC_VERSION" in getattr(os, "confstr_names", {}) and \
    "glibc" in (os.confstr("CS_GNU_LIBC_VERSION") or "")

#: In a job thread of a fresh process: allocate and free an array of a texture level's size;
#: prints the MB glibc mapped for it (mmap) and the MB it keeps free in its heap afterwards.
ARRAY = """
import ctypes, sys, threading
import numpy as np
class MallInfo2(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks", "hblkhd",
                                                "usmblks", "fsmblks", "uordblks", "fordblks", "keepcost")]
libc = ctypes.CDLL(None)
libc.mallinfo2.restype = MallInfo2
if sys.argv[1] == "tuned":
    from fourtex.batch.allocator import tune_allocator
    print(tune_allocator(), tune_allocator())
out = {}
def job():
    before = libc.mallinfo2()
    a = np.ones(25 << 17)  # 25 MB: a 1024x1024 RGB level in float64
    alive = libc.mallinfo2()
    del a
    after = libc.mallinfo2()
    out.update(mapped=(alive.hblkhd - before.hblkhd) >> 20, kept=(after.fordblks - before.fordblks) >> 20)
thread = threading.Thread(target=job)
thread.start()
thread.join()
print(out["mapped"], out["kept"])
"""


def _array(mode: str, **env) -> list[str]:
    out = subprocess.run([sys.executable, "-c", ARRAY, mode], capture_output=True, text=True, check=True,
                         timeout=120, env={**os.environ, **env})
    return out.stdout.split()


@pytest.mark.skipif(not GLIBC, reason="the settings are glibc's mallopt (mallinfo2: glibc 2.33)")
def test_a_tuned_process_keeps_a_freed_texture_level_for_the_next():
    # glibc's defaults: the 25 MB array is mmapped and goes back to the kernel when freed (the
    # next one faults every page in again); tuned: it comes from the heap, shared by the job
    # thread, and stays there free (with the 64 MB the heap grew by), ready for the next stage.
    assert _array("default") == ["25", "0"]
    tuned, again, mapped, kept = _array("tuned")
    assert (tuned, again, mapped) == ("True", "True", "0")
    assert int(kept) >= 25


@pytest.mark.skipif(not GLIBC, reason="the settings are glibc's mallopt")
def test_fourtex_malloc_default_keeps_glibcs_defaults():
    assert _array("tuned", **{allocator.ENV: "default"}) == ["False", "False", "25", "0"]


def test_tune_is_once_per_process(monkeypatch):
    calls = []
    monkeypatch.setattr(allocator, "_STATE", {"tuned": None})
    monkeypatch.setattr(allocator, "_tune", lambda: calls.append(1) or True)
    assert allocator.tune_allocator() and allocator.tune_allocator()
    assert calls == [1]


def test_a_refused_setting_leaves_the_others_set(monkeypatch):
    asked = []

    class Mallopt:  # a C function: it takes argtypes and restype
        def __call__(self, param, value):
            asked.append(param)
            return 0 if param == allocator.M_MMAP_THRESHOLD else 1  # as a 32-bit glibc refuses 32 MB

    class Libc:
        gnu_get_libc_version = object()
        mallopt = Mallopt()

    monkeypatch.setattr(allocator.sys, "platform", "linux")
    monkeypatch.setattr(allocator.ctypes, "CDLL", lambda name: Libc())
    monkeypatch.delenv(allocator.ENV, raising=False)
    assert allocator._tune() is False
    assert asked == [param for param, _ in allocator.SETTINGS]


def test_other_platforms_are_left_alone(monkeypatch):
    monkeypatch.setattr(allocator.sys, "platform", "darwin")
    assert allocator._tune() is False
