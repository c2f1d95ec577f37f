"""Resource limits: how much memory this process may use, and the pixel counts that follow from it.

Every command refuses, before doing the work, an input or a request whose working set
cannot fit (docs/robustness.md). The budget is the smallest of the machine's physical
memory, the cgroup's ``memory.max`` and the address-space limit (``ulimit -v``), so a
container or a test that caps memory gets a clear refusal instead of a MemoryError
half-way through.
"""

from __future__ import annotations

import os
import resource

__all__ = ["memory_budget", "available_memory", "default_max_pixels", "max_render_pixels", "MAX_PIXELS_ENV",
           "PREPROCESS_BYTES_PER_PIXEL", "RENDER_BYTES_PER_PIXEL", "MAX_SIDE", "MAX_STORED_ENTRIES"]

#: Upper bound on bins x entries per bundle (~1.5 GB of coefficients as complex128 RGB):
#: ``frequencies="all"`` on a large texture would otherwise exhaust memory. Also the
#: most frequencies one bin may ask for. (Here, not in ``params``, so the CLI's option
#: types check it without importing numpy: ``fourtex --help`` stays light.)
MAX_STORED_ENTRIES = 2**25

#: Peak working set of ``fourtex preprocess`` per level-0 pixel of an RGBA texture, with
#: margin: measured 132-171 B (float64 texels, complex spectrum, harsh pyramid, candidate
#: arrays; 1024^2 and 2048^2 RGBA, one thread), plus reading (8-bit codes and their float64
#: copy) and the float32 copies written out, rounded up to a power of two.
PREPROCESS_BYTES_PER_PIXEL = 256
#: Peak working set of ``render-preview`` per output pixel, with margin: measured 350-500 B
#: (rays, hits, (s, t), 2x2 Jacobians, per-pixel lookups; slope.toml at 512^2 and 1024^2).
RENDER_BYTES_PER_PIXEL = 1024
#: Largest image side anywhere (OpenImageIO's own limit for most formats is 2^31; a side
#: beyond 2^20 with any useful height already exceeds any memory budget).
MAX_SIDE = 1 << 20
#: Environment variable that overrides the default pixel limit of image reads (the
#: ``--max-pixels`` options set it, so batch worker processes inherit it).
MAX_PIXELS_ENV = "FOURTEX_MAX_PIXELS"


def _cgroup_limit() -> int | None:
    for path in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            with open(path) as f:
                text = f.read().strip()
        except OSError:
            continue
        if text.isdigit():
            return int(text)
    return None


def _address_space_used() -> int:
    """Bytes of address space this process already maps (``/proc/self/statm``), 0 where unknown.

    Under ``ulimit -v`` it is the limit that counts, not resident memory: Python with
    numpy, numba and OpenImageIO loaded already maps about 480 MiB.
    """
    try:
        with open("/proc/self/statm") as f:
            pages = int(f.read().split()[0])
        return pages * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError, AttributeError):
        return 0


def memory_budget() -> int:
    """Bytes this process may use: min(physical memory, cgroup limit, RLIMIT_AS), at least 256 MiB.

    A property of the machine and its limits, the same in every process: the pixel
    limits of reads and of the validators follow from it (a bundle that loads in one
    process loads in the next).
    """
    limits = []
    try:
        limits.append(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        pass
    cg = _cgroup_limit()
    if cg:
        limits.append(cg)
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft not in (resource.RLIM_INFINITY, -1) and soft > 0:
        limits.append(soft)
    return max(min(limits) if limits else 8 << 30, 256 << 20)


def available_memory() -> int:
    """What is left of :func:`memory_budget` for new work: under ``ulimit -v``, less the address space already mapped.

    What a memory estimate is compared with before the work (issue 23): a 2048^2 RGBA
    texture (estimated 1.0 GiB) under ``ulimit -v`` 1.2 GB passed the check against the
    whole limit and failed with MemoryError half-way, the process having mapped 480 MiB
    before starting.
    """
    budget = memory_budget()
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft not in (resource.RLIM_INFINITY, -1) and soft > 0:
        budget = min(budget, max(soft - _address_space_used(), 0))
    return budget


def default_max_pixels() -> int:
    """The pixel limit of image reads: ``$FOURTEX_MAX_PIXELS``, else what the memory budget holds.

    ``memory_budget() // PREPROCESS_BYTES_PER_PIXEL``: about 100 million pixels (a
    10000 x 10000 texture) on a 24 GiB machine.

    Raises
    ------
    ValueError
        ``$FOURTEX_MAX_PIXELS`` is not a positive integer.
    """
    env = os.environ.get(MAX_PIXELS_ENV)
    if env:
        if not env.strip().isdigit() or int(env) < 1:
            raise ValueError(f"${MAX_PIXELS_ENV} must be a positive integer, got {env!r}")
        return int(env)
    return memory_budget() // PREPROCESS_BYTES_PER_PIXEL


def max_render_pixels() -> int:
    """Largest ``W x H`` a render may ask for: ``memory_budget() // RENDER_BYTES_PER_PIXEL``.

    About 25 million pixels (5000 x 5000) on a 24 GiB machine.
    """
    return memory_budget() // RENDER_BYTES_PER_PIXEL
