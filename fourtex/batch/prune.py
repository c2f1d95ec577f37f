"""Orphans: outputs under OUT whose sources are no longer inputs, found by every run, removed with ``--prune``.

A texture deleted or renamed in the library leaves its bundle behind, and ``verify``
calls it valid. A batch run therefore lists the outputs of its own kind under OUT that
none of this run's inputs maps to (``preprocess``: ``*.ftex`` bundles; ``sbm``: ``*.sbm``
files and their text exports), and ``--prune`` removes them. Only fourtex's own outputs
are ever touched: a ``.ftex`` folder counts only if its ``manifest.json`` says
``"format": "fourtex-bundle"``, a ``.sbm`` file only if it starts with the SBM magic;
anything else under OUT (a README, an unreadable folder, another tool's files) is left
alone. Hidden names (temporaries among them) are not entered.

Removal is atomic per output: it is renamed onto a hidden temporary name of its own
(:func:`fourtex.io.atomic.temporary_affixes`, kind ``old``) and only then deleted, so an
interrupted prune leaves each orphan whole or gone, and what a killed one left is a
temporary :mod:`fourtex.batch.cleanup` removes.

With shards (docs/batch.md, "Shards for CI matrices"), "this run's inputs" are every input
discovered, before the shard split, so no shard calls another shard's output an orphan;
and a shard lists and prunes only the orphans whose output key falls in its own shard
(:func:`fourtex.batch.discover.shard_of`), so the shards of one matrix writing into one
folder prune every orphan exactly once and never race for the same one.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

from fourtex.batch.discover import shard_of
from fourtex.core.errors import FourtexError
from fourtex.formats.sbmfile import MAGIC
from fourtex.io.atomic import temporary_affixes
from fourtex.io.files import open_regular, read_regular, walk

__all__ = ["find_orphans", "prune"]

#: Largest manifest read to recognise a bundle (the format's own JSON limit is larger; a
#: manifest's "format" key comes first, but the whole document is parsed).
_MANIFEST_LIMIT = 64 << 20
_BUNDLE_FORMAT = "fourtex-bundle"


def _is_bundle(folder: Path) -> bool:
    """Whether ``folder`` is a fourtex bundle: its manifest parses and names the format."""
    try:
        doc = json.loads(read_regular(folder / "manifest.json", _MANIFEST_LIMIT, "manifest"))
    except (FourtexError, OSError, ValueError):
        return False
    return isinstance(doc, dict) and doc.get("format") == _BUNDLE_FORMAT


def _is_sbm(path: Path) -> bool:
    """Whether ``path`` is an SBM file (its first bytes are the magic)."""
    try:
        with open_regular(path) as f:
            return f.read(len(MAGIC)) == MAGIC
    except (FourtexError, OSError):
        return False


def _candidates(out_dir: Path, suffix: str):
    """Outputs of the kind ``suffix`` (``.ftex`` folders, ``.sbm`` files) under ``out_dir``, not hidden."""
    for here, dirs, files in walk(out_dir):  # iterative: a tree of any depth
        names = dirs if suffix == ".ftex" else files
        found = [here / n for n in names if n.endswith(suffix) and not n.startswith(".")]
        dirs[:] = [d for d in dirs if not d.startswith(".") and not d.endswith(".ftex")]  # never inside a bundle
        yield from found


def find_orphans(out_dir, outputs, *, suffix: str, shard: tuple[int, int] | None = None) -> list[str]:
    """Outputs of kind ``suffix`` under ``out_dir`` that are none of ``outputs`` (sorted paths).

    Parameters
    ----------
    out_dir : str or Path
        The output folder of the run.
    outputs : iterable of str
        Every output this run's inputs map to (all of them, before any shard split).
    suffix : {".ftex", ".sbm"}
        The command's kind of output.
    shard : (int, int), optional
        ``(index, count)``: keep only orphans whose key (path relative to ``out_dir``)
        falls in this shard.
    """
    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        return []
    mine = {os.path.abspath(o) for o in outputs}
    orphans = []
    for path in _candidates(out_dir, suffix):
        if os.path.abspath(path) in mine:
            continue
        if shard and shard_of(path.relative_to(out_dir).as_posix(), shard[1]) != shard[0]:
            continue
        if (_is_bundle(path) if suffix == ".ftex" else _is_sbm(path)):
            orphans.append(str(path))
    return sorted(orphans)


def _remove(path: Path) -> None:
    """Rename ``path`` onto a fresh hidden temporary of its own, then delete that (see the module docstring)."""
    prefix, suffix = temporary_affixes(path, "old" if path.is_dir() else "file")
    if path.is_dir():
        tmp = Path(tempfile.mkdtemp(prefix=prefix, suffix=suffix, dir=path.parent))
        os.replace(path, tmp)  # onto the empty folder: one rename, the bundle is whole or gone
        shutil.rmtree(tmp)
    else:
        fd, name = tempfile.mkstemp(prefix=prefix, suffix=suffix, dir=path.parent)
        os.close(fd)
        os.replace(path, name)
        os.unlink(name)


def prune(orphans) -> tuple[list[str], list[tuple[str, str]]]:
    """Remove each orphan (and an SBM file's text export ``<file>.txt``).

    Returns
    -------
    (list of str, list of (str, str))
        What was removed, and ``(path, reason)`` of each orphan that could not be (a
        read-only folder); one failure does not stop the others.
    """
    removed, failed = [], []
    for orphan in orphans:
        p = Path(orphan)
        text = p.with_name(p.name + ".txt")
        try:
            _remove(p)
            removed.append(str(p))
            if p.suffix == ".sbm" and text.is_file():
                _remove(text)
                removed.append(str(text))
        except OSError as e:
            failed.append((str(p), e.strerror or str(e)))
    return removed, failed
