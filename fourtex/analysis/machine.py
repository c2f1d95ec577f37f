"""Where a report was measured: cores, load, platform, package versions and (compare reports) the GL renderer."""

from __future__ import annotations

import os
import platform
from importlib import metadata

__all__ = ["VERSIONED", "gl_status", "machine_info"]

#: The packages whose versions a report records.
VERSIONED = ("fourtex", "numpy", "numba", "scipy", "OpenImageIO", "matplotlib", "Pillow", "moderngl")

_STATUS: dict = {}


def gl_status() -> tuple[str | None, str]:
    """``(renderer, "")`` when the GL filters can run, else ``(None, reason)``; probed once per process.

    The GL filter is looked up by its registry name, so :mod:`fourtex.gpu` (a peer layer)
    is not imported here; its ``device()`` says which renderer runs it, or raises.
    """
    if "status" not in _STATUS:
        import importlib  # deferred: the filters load numba (2.7 s); a batch page's machine facts need none

        F = importlib.import_module("fourtex.sampling.filters")

        try:
            _STATUS["status"] = (str(F.get_filter("gl-fourier").device()), "")
        except (ValueError, RuntimeError) as e:  # extra missing / no context
            _STATUS["status"] = (None, " ".join(str(e).split()))
    return _STATUS["status"]


def machine_info(*, gl: bool = True) -> dict:
    """Cores (all, usable), load averages (1, 5, 15 min, now), platform, Python, package versions, GL renderer.

    ``gl=False`` leaves the GL renderer out (no context is probed): the batch report page,
    whose work never touches the GPU.
    """
    try:
        usable = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not on Linux
        usable = os.cpu_count()
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except (AttributeError, OSError):  # not on this platform
        load = None
    versions = {}
    for name in VERSIONED:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    info = {"cpus": os.cpu_count(), "python": platform.python_version(), "usable_cpus": usable,
            "load_average": load, "platform": platform.platform(), "processor": platform.machine(),
            "versions": versions}
    if gl:
        renderer, reason = gl_status()
        info.update({"gl_renderer": renderer, **({"gl_unavailable": reason} if renderer is None else {})})
    return info
