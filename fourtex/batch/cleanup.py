"""Temporaries left by killed runs: found by fourtex's own naming, removed by the next run.

:mod:`fourtex.io.atomic` writes every output under a hidden sibling name and renames it
into place; a process killed mid-write (``kill -9``, the out-of-memory killer, a dead
Dask worker) leaves that temporary behind. The names are exact, so nothing else is ever
touched: for an output ``brick.ftex`` (a folder) ``.brick.ftex.XXXXXXXX.tmp`` and the
swapped-out old bundle ``.brick.ftex.XXXXXXXX.old``; for a file ``a.sbm``
``.a.XXXXXXXX.tmp.sbm`` (``XXXXXXXX``: the 8 characters of :mod:`tempfile`'s names).

A batch removes the temporaries *of its own outputs* only: those older than the run
when it starts (killed runs before it), and at the end those its own killed workers left.
Shards writing into one folder at the same time therefore never touch each other's work.
"""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

from fourtex.io.atomic import temporary_affixes
from fourtex.io.files import walk

_RANDOM = r"[a-z0-9_]{8}"


def temporary_pattern(output) -> re.Pattern:
    """The names of the temporaries `fourtex.io.atomic` creates for ``output`` (folder or file).

    Built from :func:`fourtex.io.atomic.temporary_affixes`, so a long name's shortened
    temporaries are found too.
    """
    names = [temporary_affixes(output, kind) for kind in ("folder", "old", "file")]
    alts = "|".join(rf"{re.escape(prefix)}{_RANDOM}{re.escape(suffix)}" for prefix, suffix in names)
    return re.compile(rf"^(?:{alts})$")


#: Any name `fourtex.io.atomic` gives a temporary (for listing, never for removing).
_ANY = re.compile(rf"^\..+\.{_RANDOM}\.(?:tmp|old|tmp\.[^.]+)$")


def find_temporaries(root) -> list[Path]:
    """Every fourtex temporary anywhere under ``root`` (not descending into them)."""
    found = []
    for here, dirs, files in walk(root):  # iterative: a tree of any depth
        found.extend(here / n for n in dirs + files if _ANY.match(n))
        dirs[:] = [d for d in dirs if not d.startswith(".")]
    return sorted(found)


def temporaries_of(outputs) -> list[Path]:
    """Existing temporaries of the given output paths (any output; one folder listing each)."""
    by_folder: dict[Path, list[re.Pattern]] = {}
    for out in outputs:
        p = Path(out)
        by_folder.setdefault(p.parent, []).append(temporary_pattern(p))
        if p.suffix == ".sbm":  # its text export, <stem>.sbm.txt
            by_folder[p.parent].append(temporary_pattern(p.with_name(p.name + ".txt")))
    found = []
    for folder, patterns in by_folder.items():
        try:
            names = os.listdir(folder)
        except OSError:
            continue
        found.extend(folder / n for n in sorted(names) if n.startswith(".") and any(r.match(n) for r in patterns))
    return found


def remove_temporaries(outputs, *, older_than: float | None = None, newer_than: float | None = None) -> list[Path]:
    """Remove the temporaries of ``outputs`` whose modification time is in the given window.

    Parameters
    ----------
    outputs : iterable of str or Path
    older_than, newer_than : float, optional
        POSIX timestamps: remove only temporaries modified before ``older_than`` /
        at or after ``newer_than``.

    Returns
    -------
    list of Path
        What was removed.
    """
    removed = []
    for p in temporaries_of(outputs):
        try:
            st = os.lstat(p)
        except OSError:
            continue
        if older_than is not None and not st.st_mtime < older_than:
            continue
        if newer_than is not None and not st.st_mtime >= newer_than:
            continue
        try:
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            else:
                p.unlink()
        except OSError:
            continue  # gone already, or not ours to remove
        removed.append(p)
    return removed
