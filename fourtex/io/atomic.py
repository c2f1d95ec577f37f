"""Atomic writes: every output appears complete under its name, or not at all.

A file is written under a temporary sibling name and renamed onto its final path
only when the writer finished without an exception; a folder (a bundle) is built
in a temporary sibling folder and swapped into place. On any failure the temporary
is removed and the destination is untouched. Temporary names start with ``.`` and
end in ``.tmp`` (files keep their extension after it, so writers that choose the
format by extension still work), so folder scans skip them.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

__all__ = ["atomic_path", "atomic_open", "atomic_write", "atomic_dir", "replace_dir", "file_mode", "dir_mode"]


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


@contextmanager
def atomic_path(path):
    """Yield a temporary sibling path of ``path``; rename it onto ``path`` on success.

    The temporary keeps ``path``'s extension. On an exception inside the block, or
    when the final rename fails (read-only folder, a folder in the way), the
    temporary is removed and the exception propagates.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}", dir=path.parent)
    os.close(fd)
    tmp = Path(name)
    try:
        os.chmod(tmp, file_mode())
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@contextmanager
def atomic_open(path):
    """Yield a binary file open on a temporary sibling of ``path``; closed and renamed on success."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            yield f


def atomic_write(path, data) -> None:
    """Write ``data`` (bytes, or str as UTF-8) to ``path`` atomically."""
    if isinstance(data, str):
        data = data.encode("utf-8")
    with atomic_open(path) as f:
        f.write(data)


def replace_dir(src: Path, dst: Path) -> None:
    """Move folder ``src`` onto ``dst``; an existing ``dst`` is swapped out first, then removed."""
    old = None
    if dst.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{dst.name}.", suffix=".old", dir=dst.parent))
        os.rmdir(old)
        os.replace(dst, old)
    os.replace(src, dst)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


@contextmanager
def atomic_dir(path):
    """Yield a temporary sibling folder of ``path``; swap it onto ``path`` on success."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    try:
        os.chmod(tmp, dir_mode())
        yield tmp
        replace_dir(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
