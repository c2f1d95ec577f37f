"""Which textures a batch processes: files and folders expanded into tasks with their output paths.

One rule for every batch command (``fourtex preprocess`` writes ``<stem>.ftex`` bundles,
``fourtex sbm`` ``<stem>.sbm`` files):

- an input is a file whose extension, in any case, is an image extension
  (:data:`fourtex.core.constants.IMAGE_EXTENSIONS`), named directly or found in a folder
  (one rule: a regular file named directly with another extension is refused, a file in a folder
  with another extension is ignored and counted in :attr:`Discovery.ignored` with why).
  Folders are searched recursively; hidden files and folders and the inside of bundles
  are ignored too. A file found under a folder lands at
  ``OUT/<path relative to that folder>/<stem><suffix>``, a file named directly at
  ``OUT/<stem><suffix>``; the same file reached twice counts once.
- ``--normal-maps GLOB`` patterns are matched, ignoring case, against the input's path
  relative to its input root (the folder given, or for a file named directly its name):
  a pattern with a ``/`` against the whole relative path (POSIX separators), one without
  against the file name; ``*`` and ``?`` as :mod:`fnmatch` (``*`` also crosses ``/``).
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


@dataclass(frozen=True)
class Discovery:
    """What discovery found: the tasks, and the files in the input folders it ignored.

    Attributes
    ----------
    tasks : list of Task
    ignored : tuple of (str, str)
        ``(path, why)`` per file or folder ignored under an input folder: ``"not an image
        extension"``, ``"hidden"``, ``"a bundle"`` (a folder not entered).
    """

    tasks: list
    ignored: tuple = ()


def discover(paths, out_dir, *, suffix: str = ".ftex", keep_extension: bool = False,
             normal_globs=()) -> list[Task]:
    """The tasks of :func:`find_inputs` (the same arguments): what the batch processes."""
    return find_inputs(paths, out_dir, suffix=suffix, keep_extension=keep_extension, normal_globs=normal_globs).tasks


def find_inputs(paths, out_dir, *, suffix: str = ".ftex", keep_extension: bool = False,
                normal_globs=()) -> Discovery:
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

    Returns
    -------
    Discovery

    Raises
    ------
    FourtexError
        A path that does not exist, or a file named directly whose extension is not an
        image extension.
    CollisionError
        Two inputs map to one output.
    """
    out_dir = Path(out_dir)
    tasks, seen, ignored = [], set(), []
    claimed: dict[str, list[Task]] = {}
    for p in paths:
        p = Path(p)
        if p.is_dir():
            found, skipped = _images_under(p)
            pairs = [(f, f.relative_to(p)) for f in found]
            ignored += skipped
        elif p.exists():
            # A device or FIFO is not refused here: reading it fails with its own reason (exit 1).
            if p.is_file() and not is_image_name(p.name):
                raise FourtexError(f"not an image file: {p.suffix or 'no extension'!r} is not one of the "
                                   f"extensions fourtex reads ({', '.join(IMAGE_EXTENSIONS)})", str(p))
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
            task = Task(str(f), str(out_dir / rel.parent / name), is_normal_map(rel, normal_globs), key)
            tasks.append(task)
            claimed.setdefault(key.casefold(), []).append(task)
    collisions = {group[0].output: [t.source for t in group] for group in claimed.values() if len(group) > 1}
    if collisions:
        raise CollisionError(collisions, keep_extension=keep_extension)
    return Discovery(tasks, tuple(ignored))


def is_image_name(name: str) -> bool:
    """Whether a file name has an image extension (in any case): the one rule of what is an input."""
    return Path(name).suffix.lower() in IMAGE_EXTENSIONS


def _images_under(folder: Path) -> tuple[list[Path], list]:
    """The inputs under ``folder`` (sorted), and ``(path, why)`` of what it ignored."""
    found, ignored = [], []
    for root, dirs, files in walk(folder):  # iterative: a tree of any depth (issue 23)
        # hidden folders (temporaries among them) and bundles are never inputs
        keep = []
        for d in sorted(dirs):
            why = "hidden" if d.startswith(".") else "a bundle" if d.lower().endswith(".ftex") else None
            if why:
                ignored.append((str(Path(root, d)), why))
            else:
                keep.append(d)
        dirs[:] = keep
        for f in sorted(files):
            why = "hidden" if f.startswith(".") else None if is_image_name(f) else "not an image extension"
            if why:
                ignored.append((str(Path(root, f)), why))
            else:
                found.append(Path(root, f))
    return sorted(found), ignored


def is_normal_map(rel_path, extra_globs=()) -> bool:
    """Whether an input is a normal map: its name matches ``*_normal.*``, ``*_nrm.*``, ``*_n.*`` or a glob.

    ``rel_path`` is the input's path relative to its input root; ``extra_globs`` match as
    the module docstring says (ignoring case; with a ``/`` against the whole relative path,
    without against the name).
    """
    rel = Path(rel_path).as_posix().casefold()
    name = rel.rsplit("/", 1)[-1]
    return any(fnmatch.fnmatchcase(name, g) for g in NORMAL_MAP_PATTERNS) or any(
        fnmatch.fnmatchcase(rel if "/" in g else name, g.casefold()) for g in extra_globs)


def parse_shard(text: str) -> tuple[int, int]:
    """``"I/N"`` (1 <= I <= N) -> ``(I, N)``; ValueError otherwise."""
    m = re.fullmatch(r"\s*(\d+)\s*/\s*(\d+)\s*", str(text))
    if not m:
        raise ValueError(f"expected I/N (e.g. 2/4), got {text!r}")
    i, n = int(m.group(1)), int(m.group(2))
    if n < 1:
        raise ValueError(f"the shard count N in I/N must be at least 1, got {text!r}")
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
