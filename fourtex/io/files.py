"""Opening inputs safely: only regular files, checked on the open descriptor before any byte is read.

A FIFO blocks its reader until a writer comes; ``/dev/zero`` or ``/dev/urandom`` stream
for ever. Inputs named on the command line or found in folders must therefore be
regular files; :func:`open_regular` opens without blocking (``O_NONBLOCK``), checks the
descriptor with ``fstat`` (no race with a rename in between) and only then reads.
Every file fourtex reads goes through it: images and bundles' EXR files, manifests,
SBM files and their text exports (issue 23). :func:`read_regular` adds a size bound
for the files read whole (manifests, headers), checked before the first byte.

:func:`walk` lists a folder tree without recursion: Python 3.11's ``os.walk`` recurses
once per level and raises RecursionError in a tree about 1,000 folders deep.
"""

from __future__ import annotations

import os
import stat
from contextlib import contextmanager
from pathlib import Path

from fourtex.core.errors import FourtexError

__all__ = ["open_regular", "read_regular", "check_regular", "describe_mode", "walk", "make_folders", "library_path"]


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
        raise FourtexError("no such file", os.fspath(path)) from None
    except OSError as e:
        raise FourtexError(f"cannot read ({e.strerror or e})", os.fspath(path)) from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise FourtexError(f"not a regular file ({describe_mode(mode)})", os.fspath(path))
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_regular(path, limit: int, what: str = "file") -> bytes:
    """Every byte of the regular file ``path``, refused when it holds more than ``limit`` bytes.

    The size is checked on the open descriptor before reading, and at most
    ``limit + 1`` bytes are ever read (a file growing meanwhile is refused too), so a
    FIFO, ``/dev/zero`` or a huge file never hangs or exhausts memory.

    Raises
    ------
    FourtexError
        Missing, unreadable, not a regular file, or larger than ``limit``; names the
        file and says which ``what`` it was.
    """
    with open_regular(path) as f:
        size = os.fstat(f.fileno()).st_size
        if size > limit:
            raise FourtexError(f"{size:,} bytes, more than a {what} may have ({limit:,})", os.fspath(path))
        try:
            data = f.read(limit + 1)
        except OSError as e:
            raise FourtexError(f"cannot read ({e.strerror or e})", os.fspath(path)) from None
    if len(data) > limit:
        raise FourtexError(f"grew past {limit:,} bytes while being read (a {what} may have at most that)",
                           os.fspath(path))
    return data


def walk(top):
    """Yield ``(folder, dirs, files)`` for ``top`` and every folder below it, like ``os.walk``.

    Top-down, names sorted, symbolic links to folders listed in ``dirs`` but not
    entered, unreadable folders skipped (as ``os.walk`` does). The caller may prune
    ``dirs`` in place. Iterative: a tree of any depth, never a RecursionError.
    """
    stack = [Path(top)]
    while stack:
        folder = stack.pop()
        try:
            with os.scandir(folder) as it:
                entries = list(it)
        except OSError:
            continue
        dirs, files, links = [], [], set()
        for e in entries:
            try:
                is_dir = e.is_dir()
            except OSError:
                is_dir = False
            (dirs if is_dir else files).append(e.name)
            if is_dir and e.is_symlink():
                links.add(e.name)
        dirs.sort()
        files.sort()
        yield folder, dirs, files
        # Reversed onto the stack, so that folders are entered in sorted order.
        stack.extend(folder / d for d in reversed(dirs) if d not in links)


def make_folders(path) -> None:
    """``mkdir -p path`` without recursion (``Path.mkdir(parents=True)`` and ``os.makedirs`` recurse once per
    missing level, a RecursionError for an output 1,100 folders deep)."""
    path = Path(path)
    missing = []
    while not path.is_dir():
        missing.append(path)
        if path.parent == path:
            break
        path = path.parent
    for folder in reversed(missing):
        try:
            folder.mkdir()
        except FileExistsError:
            if not folder.is_dir():
                raise


def _utf8(text: str) -> bool:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


@contextmanager
def library_path(path, *, write: bool = False):
    """Yield a name of ``path`` that libraries taking UTF-8 strings accept (OpenImageIO's Python bindings).

    POSIX file names are bytes; Python keeps those that are not UTF-8 as lone
    surrogates, and OpenImageIO's bindings refuse such a string (a TypeError traceback,
    issue 23). Such a path is reached through ``/proc/self/fd``: the folder's descriptor
    plus the file's name when the name itself is UTF-8 (always for fourtex's
    temporaries, see :func:`fourtex.io.atomic.temporary_affixes`), else, for reading,
    the file's own descriptor. The descriptors stay open for the block.

    Raises
    ------
    FourtexError
        A name that is not UTF-8 on a system without ``/proc/self/fd``, or one to be
        written (only a file's name in a folder can be created).
    """
    text = os.fsdecode(os.fspath(path))
    if _utf8(text):
        yield text
        return
    if not os.path.isdir("/proc/self/fd"):
        raise FourtexError("a file name that is not UTF-8: OpenImageIO takes UTF-8 names only (and this system has "
                           "no /proc/self/fd to reach the file otherwise)", text)
    folder, name = os.path.split(text)
    if _utf8(name):
        try:
            fd = os.open(folder or ".", os.O_RDONLY | getattr(os, "O_DIRECTORY", 0) | getattr(os, "O_CLOEXEC", 0))
        except OSError as e:
            raise FourtexError(f"cannot open its folder ({e.strerror or e})", text) from None
        try:
            yield f"/proc/self/fd/{fd}/{name}"
        finally:
            os.close(fd)
        return
    if write:
        raise FourtexError("cannot be written through OpenImageIO: its name is not UTF-8", text)
    with open_regular(text) as f:
        yield f"/proc/self/fd/{f.fileno()}"
