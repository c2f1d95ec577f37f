"""Which textures a batch processes: files and folders expanded into tasks with their output paths.

One rule for every batch command (``fourtex preprocess`` writes ``<stem>.ftex`` bundles,
``fourtex sbm`` ``<stem>.sbm`` files):

- a folder is searched recursively for files whose extension, in any case, is an image
  extension (:data:`fourtex.core.constants.IMAGE_EXTENSIONS`); hidden files and folders
  and the inside of bundles are skipped. A file found under a folder lands at
  ``OUT/<path relative to that folder>/<stem><suffix>``, a file named directly at
  ``OUT/<stem><suffix>``; the same file reached twice counts once.
- every output path is computed before any work, and two inputs that map to one output
  -- compared ignoring case, as macOS and Windows file systems do, so ``tex.png`` and
  ``tex.PNG`` collide -- fail the whole run up front (:class:`CollisionError`), unless
  ``keep_extension`` names outputs ``<name>.<ext><suffix>`` (``gravel.png.ftex``).
- :func:`shard` splits the tasks deterministically by output path, for CI matrices.
"""

from __future__ import annotations

import fnmatch
import hashlib
import os
import re
from dataclasses import dataclass
from pathlib import Path

from fourtex.core.constants import IMAGE_EXTENSIONS
from fourtex.core.errors import FourtexError
from fourtex.io.files import walk

NORMAL_MAP_PATTERNS = ("*_normal.*", "*_nrm.*", "*_n.*")


@dataclass(frozen=True)
class Task:
    """One texture of a batch.

    Attributes
    ----------
    source : str
        The input image, as the user reached it.
    output : str
        Where its output goes (a ``.ftex`` bundle folder or a ``.sbm`` file).
    normal_map : bool
        Named like a normal map (``preprocess`` stores an SBM file in its bundle).
    key : str
        The output path relative to the output folder (POSIX separators): what shards
        split on, the same on every machine.
    """

    source: str
    output: str
    normal_map: bool = False
    key: str = ""

    @property
    def bundle(self) -> str:
        """The output of a ``preprocess`` task (its bundle folder)."""
        return self.output


class CollisionError(FourtexError):
    """Two or more inputs map to one output path (``collisions``: output -> sources)."""

    def __init__(self, collisions: dict, *, keep_extension: bool):
        self.collisions = collisions
        lines = []
        for output, sources in collisions.items():
            lines.append(f"{' and '.join(sources)} -> {output}")
        hint = ("rename one of them" if keep_extension else
                "rename one of them, or pass --keep-extension to name outputs <name>.<ext>"
                + Path(next(iter(collisions))).suffix)
        n = len(collisions)
        head = (f"{'an output is' if n == 1 else f'{n} outputs are'} claimed by more than one input "
                f"(names compared ignoring case; {hint}):")
        super().__init__(head + "\n  " + "\n  ".join(lines[:20]) + ("\n  ..." if n > 20 else ""))


def discover(paths, out_dir, *, suffix: str = ".ftex", keep_extension: bool = False,
             normal_globs=()) -> list[Task]:
    """Expand files and folders into tasks (see the module docstring for the rules).

    Parameters
    ----------
    paths : list of str or Path
        Files and folders.
    out_dir : str or Path
        The output folder.
    suffix : str
        The output's extension (``".ftex"``, ``".sbm"``).
    keep_extension : bool
        Name outputs ``<name>.<ext><suffix>`` instead of ``<stem><suffix>``.
    normal_globs : sequence of str
        Extra patterns of normal-map file names.

    Raises
    ------
    FourtexError
        A path that does not exist.
    CollisionError
        Two inputs map to one output.
    """
    out_dir = Path(out_dir)
    tasks, seen = [], set()
    claimed: dict[str, list[Task]] = {}
    for p in paths:
        p = Path(p)
        if p.is_dir():
            pairs = [(f, f.relative_to(p)) for f in _images_under(p)]
        elif p.exists():
            pairs = [(p, Path(p.name))]
        else:
            raise FourtexError("no such file or folder", str(p))
        for f, rel in pairs:
            real = os.path.realpath(f)
            if real in seen:
                continue
            seen.add(real)
            name = (rel.name if keep_extension else rel.stem) + suffix
            key = (rel.parent / name).as_posix()
            task = Task(str(f), str(out_dir / rel.parent / name), is_normal_map(f, normal_globs), key)
            tasks.append(task)
            claimed.setdefault(key.casefold(), []).append(task)
    collisions = {group[0].output: [t.source for t in group] for group in claimed.values() if len(group) > 1}
    if collisions:
        raise CollisionError(collisions, keep_extension=keep_extension)
    return tasks


def _images_under(folder: Path) -> list[Path]:
    found = []
    for root, dirs, files in walk(folder):  # iterative: a tree of any depth (issue 23)
        # hidden folders (temporaries among them) and bundles are never inputs
        dirs[:] = sorted(d for d in dirs if not d.startswith(".") and not d.lower().endswith(".ftex"))
        found.extend(Path(root, f) for f in sorted(files)
                     if not f.startswith(".") and Path(f).suffix.lower() in IMAGE_EXTENSIONS)
    return sorted(found)


def is_normal_map(path, extra_globs=()) -> bool:
    """Whether a file name marks a normal map (``*_normal.*``, ``*_nrm.*``, ``*_n.*`` or ``extra_globs``)."""
    name = Path(path).name.lower()
    return any(fnmatch.fnmatch(name, g) for g in NORMAL_MAP_PATTERNS) or any(
        fnmatch.fnmatch(str(path), g) or fnmatch.fnmatch(Path(path).name, g) for g in extra_globs)


def parse_shard(text: str) -> tuple[int, int]:
    """``"I/N"`` (1 <= I <= N) -> ``(I, N)``; ValueError otherwise."""
    m = re.fullmatch(r"\s*(\d+)\s*/\s*(\d+)\s*", str(text))
    if not m:
        raise ValueError(f"expected I/N (e.g. 2/4), got {text!r}")
    i, n = int(m.group(1)), int(m.group(2))
    if not 1 <= i <= n:
        raise ValueError(f"shard index must be in 1..{n}, got {i}")
    return i, n


def shard_of(key: str, count: int) -> int:
    """The shard (1..count) of an output key: SHA-256 of the key, modulo ``count``.

    By hash rather than by position, so adding a texture to the library moves no other
    texture to another shard (each shard's cache stays warm).
    """
    raw = key.encode("utf-8", "surrogateescape")  # a name that is not UTF-8 hashes as its own bytes
    return int.from_bytes(hashlib.sha256(raw).digest()[:8], "big") % count + 1


def shard(tasks: list[Task], index: int, count: int) -> list[Task]:
    """The tasks of shard ``index`` of ``count`` (order kept); shards 1..count partition the tasks."""
    if not 1 <= index <= count:
        raise ValueError(f"shard index must be in 1..{count}, got {index}")
    return [t for t in tasks if shard_of(t.key, count) == index]
