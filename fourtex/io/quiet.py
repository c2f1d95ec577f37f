"""Library noise: what C libraries (libpng, libjpeg, libtiff) print straight to file descriptor 2.

OpenImageIO reports every read failure through its own error string, which fourtex puts
in its message; the codec libraries below it also print their own lines (``libpng
error: ... bad header``) to the process's stderr, where no Python code can catch them.
:func:`captured_stderr` points descriptor 2 at a temporary file for the duration of a
read, so the text can be attached to fourtex's message (or dropped) instead of leaking.
"""

from __future__ import annotations

import os
import sys
import tempfile
import threading
from contextlib import contextmanager

_LOCK = threading.Lock()
_state = {"depth": 0, "saved": -1, "file": None}


class Captured:
    """Text written to descriptor 2 while the capture was active (:attr:`text`, stripped)."""

    text: str = ""


@contextmanager
def captured_stderr():
    """Redirect file descriptor 2 to a temporary file for the block; yields a `Captured`.

    Nested and concurrent uses (threads reading images at once) share one redirection,
    which the last to leave restores; each sees the text written while it was active.
    Python's own ``sys.stderr`` is flushed first, so nothing written before is lost.
    """
    got = Captured()
    with _LOCK:
        if _state["depth"] == 0:
            try:
                sys.stderr.flush()
            except (AttributeError, ValueError, OSError):
                pass
            try:
                f = tempfile.TemporaryFile()  # noqa: SIM115 -- lives across calls, closed when depth returns to 0
                saved = os.dup(2)
                os.dup2(f.fileno(), 2)
            except OSError:  # no descriptor 2 or no temporary folder: read without capturing
                f = None
            else:
                _state.update(saved=saved, file=f)
        f = _state["file"]
        if f is not None:
            _state["depth"] += 1
            start = os.lseek(f.fileno(), 0, os.SEEK_END)
    try:
        yield got
    finally:
        if f is not None:
            with _LOCK:
                fd = f.fileno()
                end = os.lseek(fd, 0, os.SEEK_END)
                got.text = os.pread(fd, end - start, start).decode("utf-8", "replace").strip()
                _state["depth"] -= 1
                if _state["depth"] == 0:
                    os.dup2(_state["saved"], 2)
                    os.close(_state["saved"])
                    f.close()
                    _state.update(saved=-1, file=None)
