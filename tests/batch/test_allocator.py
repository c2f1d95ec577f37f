"""The batch's allocator settings (fourtex.batch.allocator): freed texture memory is reused."""

import os
import subprocess
import sys

import pytest

from fourtex.batch import allocator

GLIBC = "CS_GNU_LIBC_VERSION" in getattr(os, "confstr_names", {}) and \
    "glibc" in (os.confstr("CS_GNU_LIBC_VERSION") or "")

#: Two threads allocating, touching and freeing arrays of a texture's size, as two jobs do:
#: prints the page faults it took.
FAULTS = """
import resource, sys, threading
import numpy as np
if sys.argv[1] == "tuned":
    from fourtex.batch.allocator import tune_allocator
    assert tune_allocator() and tune_allocator()
def work():
    for _ in range(10):
        a = np.ones((1024, 1024, 3))  # 25 MB: a 1024x1024 RGB level in float64
        b = np.ones((512, 1024, 3))
        c = a[::2] + b
        del a, b, c
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
threads = [threading.Thread(target=work) for _ in range(2)]
for t in threads:
    t.start()
for t in threads:
    t.join()
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def _faults(mode: str) -> int:
    out = subprocess.run([sys.executable, "-c", FAULTS, mode], capture_output=True, text=True, check=True, timeout=120)
    return int(out.stdout.strip())


@pytest.mark.skipif(not GLIBC, reason="the settings are glibc's mallopt")
def test_tuned_process_reuses_freed_texture_memory():
    # Measured here: 17,000-34,000 faults with glibc's defaults, 2,600-3,200 tuned. Every
    # page of a fresh 25 MB array is a fault; reused memory takes none.
    untuned, tuned = _faults("default"), _faults("tuned")
    assert tuned * 3 < untuned, (tuned, untuned)
    assert tuned < 6000  # 20 iterations x 44 MB would be 215,000 pages without reuse


@pytest.mark.skipif(not GLIBC, reason="the settings are glibc's mallopt")
def test_tune_is_once_per_process(monkeypatch):
    calls = []
    monkeypatch.setattr(allocator, "_STATE", {"tuned": None})
    monkeypatch.setattr(allocator, "_tune", lambda: calls.append(1) or True)
    assert allocator.tune_allocator() and allocator.tune_allocator()
    assert calls == [1]


def test_other_platforms_are_left_alone(monkeypatch):
    monkeypatch.setattr(allocator.sys, "platform", "darwin")
    assert allocator._tune() is False
