"""Atomic writes: every output appears complete under its name, or not at all.

A file is written under a temporary sibling name, flushed to disk (``fsync``) and
renamed onto its final path only when the writer finished without an exception; a
folder (a bundle) is built in a temporary sibling folder and swapped into place. On
any failure -- in the writer, in the flush or in the rename -- the temporary is
removed and the destination is untouched. Temporary names start with ``.`` and end
in ``.tmp`` (files keep their extension after it, so writers that choose the format
by extension still work), so folder scans skip them.

An existing destination that is not a regular file (a folder, ``/dev/null``, a FIFO)
is never replaced: :class:`~fourtex.core.errors.FourtexError` says so before anything
is written.

:func:`atomic_group` makes several files one unit: inside it, every :func:`atomic_path`
keeps its finished temporary, and they are all renamed when the group ends without an
exception (or all removed when it fails), so a command that writes five files leaves
five new files or none.
"""

from __future__ import annotations

import contextvars
import ctypes
import errno
import hashlib
import os
import shutil
import stat
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

from fourtex.core.errors import FourtexError
from fourtex.io.files import describe_mode, make_folders

__all__ = ["atomic_path", "atomic_open", "atomic_write", "atomic_dir", "atomic_group", "replace_dir",
           "file_mode", "dir_mode", "check_replaceable", "temporary_affixes", "written"]

#: Longest file name (bytes) on the file systems fourtex writes to (Linux NAME_MAX, also
#: macOS and Windows' 255 characters).
NAME_MAX = 255
#: Characters tempfile puts between a temporary's prefix and suffix.
_RANDOM_LEN = 8


def temporary_affixes(path, kind: str = "file") -> tuple[str, str]:
    """``(prefix, suffix)`` of the temporaries of ``path``: ``.<stem>.`` and ``.tmp<ext>`` (``.tmp``/``.old``
    for a folder, ``kind`` ``"folder"``/``"old"``), with the stem shortened when the temporary's name would
    pass 255 bytes.

    The final name may be up to 255 bytes; its temporary adds ``.`` + ``.XXXXXXXX.tmp``, so
    stems of 237-250 bytes used to fail on the temporary alone (issue 23). A shortened
    stem keeps its first bytes (on a character boundary) and adds ``~`` and 8 hex digits
    of its SHA-256, so the names stay distinct and :mod:`fourtex.batch.cleanup` finds them.
    A stem that is not UTF-8 is made UTF-8 the same way (its undecodable bytes dropped,
    the digest added).
    """
    p = Path(path)
    if kind == "file":
        stem, suffix = p.stem, f".tmp{p.suffix}"
    else:
        stem, suffix = p.name, ".tmp" if kind == "folder" else ".old"
    budget = NAME_MAX - 2 - _RANDOM_LEN - len(os.fsencode(suffix))
    raw = os.fsencode(stem)
    if any("\udc80" <= c <= "\udcff" for c in stem):
        # Not UTF-8 (lone surrogates): the temporary gets a UTF-8 name, so OpenImageIO can write it
        # through its folder (fourtex.io.files.library_path).
        stem = "".join(c for c in stem if not "\udc80" <= c <= "\udcff") + "~" + hashlib.sha256(raw).hexdigest()[:8]
        raw = os.fsencode(stem)
    if len(raw) > budget:
        digest = hashlib.sha256(raw).hexdigest()[:8]
        keep = raw[:max(budget - 9, 1)]
        while keep and keep[-1] & 0xC0 == 0x80:  # never cut a UTF-8 character: drop its trailing bytes ...
            keep = keep[:-1]
        if keep and keep[-1] >= 0xC0:  # ... and its lead byte
            keep = keep[:-1]
        stem = os.fsdecode(keep) + "~" + digest
    return f".{stem}.", suffix


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def file_mode() -> int:
    """The mode an ordinary new file gets under the current umask (``mkstemp`` makes 0600)."""
    return 0o666 & ~_umask()


def dir_mode() -> int:
    """The mode an ordinary new folder gets under the current umask (``mkdtemp`` makes 0700)."""
    return 0o777 & ~_umask()


def check_replaceable(path, *, folder: bool = False) -> None:
    """Raise FourtexError unless ``path`` is absent or of the kind an atomic write may replace.

    Files may replace regular files (or symlinks, which are replaced themselves); folders
    may replace folders. Devices, FIFOs and sockets are never replaced.
    """
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    if stat.S_ISLNK(st.st_mode):
        return
    if folder:
        if not stat.S_ISDIR(st.st_mode):
            raise FourtexError(f"exists and is not a folder ({describe_mode(st.st_mode)})", str(path))
    elif not stat.S_ISREG(st.st_mode):
        raise FourtexError(f"exists and is not a regular file ({describe_mode(st.st_mode)})", str(path))


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(path: Path) -> None:
    """Best effort: make a rename in ``path`` durable (not every filesystem allows it)."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


#: The group an atomic_path belongs to: a list of (temporary, destination) still to rename.
_GROUP: contextvars.ContextVar = contextvars.ContextVar("fourtex_atomic_group", default=None)


@contextmanager
def atomic_group():
    """Make every :func:`atomic_path` inside this block one unit: all renamed at its end, or none.

    Temporaries are renamed in the order they were finished; on an exception in the
    block every temporary is removed and no destination changes. A rename failing at
    the end (rare: the folder became read-only) removes the remaining temporaries.
    Nested groups join the outer one.
    """
    if _GROUP.get() is not None:
        yield
        return
    pending: list = []
    token = _GROUP.set(pending)
    try:
        yield
    except BaseException:
        _GROUP.reset(token)
        for tmp, _ in pending:
            tmp.unlink(missing_ok=True)
        raise
    _GROUP.reset(token)
    try:
        for i, (tmp, path) in enumerate(pending):  # noqa: B007 -- i: the first not renamed, for the cleanup
            os.replace(tmp, path)
        for folder in {p.parent for _, p in pending}:
            _fsync_dir(folder)
    except BaseException:
        for tmp, _ in pending[i:]:
            tmp.unlink(missing_ok=True)
        raise


def written(path) -> Path:
    """The file that holds what ``path`` will contain: inside :func:`atomic_group`, the temporary that
    the group will rename onto ``path`` if ``path`` was written in it (the latest one), else ``path``.

    Lets a step read back what an earlier step of the same group wrote (a report page
    embedding the images written before it).
    """
    path = Path(path)
    want = os.path.abspath(path)
    for tmp, dest in reversed(_GROUP.get() or []):
        if os.path.abspath(dest) == want:
            return tmp
    return path


@contextmanager
def atomic_path(path):
    """Yield a temporary sibling path of ``path``; flush it and rename it onto ``path`` on success.

    The temporary keeps ``path``'s extension. On an exception inside the block, or
    when the flush or the final rename fails (read-only folder, a folder in the way),
    the temporary is removed and the exception propagates. Inside :func:`atomic_group`
    the rename waits for the group's end.

    Raises
    ------
    FourtexError
        ``path`` exists and is not a regular file (nothing is written).
    """
    path = Path(path)
    check_replaceable(path)
    make_folders(path.parent)  # iterative: an output folder of any depth
    tmp = None
    try:
        prefix, suffix = temporary_affixes(path)
        fd, name = tempfile.mkstemp(prefix=prefix, suffix=suffix, dir=path.parent)
        os.close(fd)
        tmp = Path(name)
        os.chmod(tmp, file_mode())
        yield tmp
        _fsync_file(tmp)
        group = _GROUP.get()
        if group is not None:
            group.append((tmp, path))
            return
        os.replace(tmp, path)
        _fsync_dir(path.parent)
    except BaseException:
        if tmp is not None:
            tmp.unlink(missing_ok=True)
        raise


@contextmanager
def atomic_open(path):
    """Yield a binary file open on a temporary sibling of ``path``; flushed, closed and renamed on success."""
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        yield f
        f.flush()


def atomic_write(path, data) -> None:
    """Write ``data`` (bytes, or str as UTF-8) to ``path`` atomically."""
    if isinstance(data, str):
        data = data.encode("utf-8", "surrogateescape")  # file names that are not UTF-8 keep their bytes
    with atomic_open(path) as f:
        f.write(data)


# --------------------------------------------------------------------------- folders

_RENAME_EXCHANGE = 2  # linux/fs.h


def _load_renameat2():
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    return fn


_renameat2 = _load_renameat2()
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap ``a`` and ``b`` atomically (Linux ``renameat2(RENAME_EXCHANGE)``); False where unsupported."""
    if _renameat2 is None:
        return False
    if _renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP, errno.ENOTSUP):
        return False  # this filesystem or kernel cannot exchange: fall back to two renames
    raise OSError(err, os.strerror(err), str(a), None, str(b))


#: Attempts of the two-rename fallback when other processes keep replacing the same folder.
_SWAP_ATTEMPTS = 1000


def replace_dir(src: Path, dst: Path) -> None:
    """Move folder ``src`` onto ``dst``, swapping out (then removing) an existing ``dst``.

    Safe when several processes replace the same ``dst`` at once: where the filesystem
    can exchange two names atomically (Linux ``renameat2``), ``dst`` always names a
    complete folder; elsewhere the old folder is moved aside under a fresh name and
    the rename retried until it wins, so every call either succeeds or raises a real
    error (never ``Directory not empty`` from a race).
    """
    src, dst = Path(src), Path(dst)
    for attempt in range(_SWAP_ATTEMPTS):
        try:
            os.rename(src, dst)  # dst absent (or an empty folder): done
            return
        except OSError as e:
            if e.errno not in (errno.ENOTEMPTY, errno.EEXIST):
                raise
        # dst is a non-empty folder (possibly written a moment ago by another process).
        if _exchange(src, dst):
            shutil.rmtree(src, ignore_errors=True)  # src now names the old folder
            return
        prefix, suffix = temporary_affixes(dst, "old")
        old = Path(tempfile.mkdtemp(prefix=prefix, suffix=suffix, dir=dst.parent))
        try:
            os.rename(dst, old)  # onto the empty fresh folder: replaces it
        except FileNotFoundError:
            os.rmdir(old)  # someone else moved dst away first: try again
            continue
        except OSError as e:
            os.rmdir(old)
            if e.errno not in (errno.ENOTEMPTY, errno.EEXIST):
                raise
            continue
        shutil.rmtree(old, ignore_errors=True)
        time.sleep(0.0001 * (attempt % 10))
    raise OSError(errno.EBUSY, f"could not replace {dst}: other processes kept replacing it", str(dst))


@contextmanager
def atomic_dir(path):
    """Yield a temporary sibling folder of ``path``; flush its files and swap it onto ``path`` on success.

    Raises
    ------
    FourtexError
        ``path`` exists and is not a folder (nothing is written).
    """
    path = Path(path)
    check_replaceable(path, folder=True)
    make_folders(path.parent)  # iterative: an output folder of any depth
    tmp = None
    try:
        prefix, suffix = temporary_affixes(path, "folder")
        tmp = Path(tempfile.mkdtemp(prefix=prefix, suffix=suffix, dir=path.parent))
        os.chmod(tmp, dir_mode())
        yield tmp
        for f in tmp.iterdir():
            if f.is_file():
                _fsync_file(f)
        _fsync_dir(tmp)
        replace_dir(tmp, path)
        _fsync_dir(path.parent)
    except BaseException:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
        raise
