"""Opening inputs safely: only regular files, checked on the open descriptor before any byte is read.

A FIFO blocks its reader until a writer comes; ``/dev/zero`` or ``/dev/urandom`` stream
for ever. Inputs named on the command line or found in folders must therefore be
regular files; :func:`open_regular` opens without blocking (``O_NONBLOCK``), checks the
descriptor with ``fstat`` (no race with a rename in between) and only then reads.
"""

from __future__ import annotations

import os
import stat

from fourtex.core.errors import FourtexError

__all__ = ["open_regular", "check_regular", "describe_mode"]


def describe_mode(mode: int) -> str:
    """``"a folder"``, ``"a FIFO"``, ``"a character device"``, ... for an ``st_mode``."""
    for test, name in ((stat.S_ISDIR, "a folder"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"),
                       (stat.S_ISREG, "a regular file"), (stat.S_ISLNK, "a symbolic link")):
        if test(mode):
            return name
    return "a special file"


def check_regular(path) -> os.stat_result:
    """``os.stat`` of ``path``; FourtexError naming it when missing or not a regular file."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise FourtexError("no such file", str(path)) from None
    except OSError as e:
        raise FourtexError(f"cannot read ({e.strerror or e})", str(path)) from None
    if not stat.S_ISREG(st.st_mode):
        raise FourtexError(f"not a regular file ({describe_mode(st.st_mode)})", str(path))
    return st


def open_regular(path):
    """Open ``path`` for binary reading if it is a regular file (a FIFO or device never blocks).

    Raises
    ------
    FourtexError
        Missing, unreadable, or not a regular file.
    """
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise FourtexError("no such file", str(path)) from None
    except OSError as e:
        raise FourtexError(f"cannot read ({e.strerror or e})", str(path)) from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise FourtexError(f"not a regular file ({describe_mode(mode)})", str(path))
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise
