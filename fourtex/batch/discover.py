"""Which textures a batch processes: files and folders expanded into tasks with their output paths."""

from __future__ import annotations

import fnmatch
import os
from dataclasses import dataclass
from pathlib import Path

from fourtex.core.constants import IMAGE_EXTENSIONS
from fourtex.core.errors import FourtexError

NORMAL_MAP_PATTERNS = ("*_normal.*", "*_nrm.*", "*_n.*")


@dataclass(frozen=True)
class Task:
    """One texture to pre-process: its source and where its bundle goes."""

    source: str
    bundle: str
    normal_map: bool = False


def discover(paths, out_dir, *, normal_globs=()) -> list[Task]:
    """Expand files and folders (recursively, by image extension) into tasks.

    A file given directly lands at ``OUT/<stem>.ftex``; a file found under a
    folder lands at ``OUT/<path relative to that folder>/<stem>.ftex``.
    Raises FourtexError for a path that does not exist.
    """
    out_dir = Path(out_dir)
    tasks, seen = [], set()
    for p in paths:
        p = Path(p)
        if p.is_dir():
            found = sorted(f for f in p.rglob("*") if f.is_file() and f.suffix.lower() in IMAGE_EXTENSIONS
                           and not any(part.startswith(".") for part in f.relative_to(p).parts)
                           and ".ftex" not in {q.suffix for q in f.relative_to(p).parents})
            pairs = [(f, f.relative_to(p)) for f in found]
        elif p.exists():
            pairs = [(p, Path(p.name))]
        else:
            raise FourtexError("no such file or folder", str(p))
        for f, rel in pairs:
            key = os.path.realpath(f)
            if key in seen:
                continue
            seen.add(key)
            bundle = out_dir / rel.parent / f"{rel.stem}.ftex"
            tasks.append(Task(str(f), str(bundle), is_normal_map(f, normal_globs)))
    return tasks


def is_normal_map(path, extra_globs=()) -> bool:
    name = Path(path).name.lower()
    return any(fnmatch.fnmatch(name, g) for g in NORMAL_MAP_PATTERNS) or any(
        fnmatch.fnmatch(str(path), g) or fnmatch.fnmatch(Path(path).name, g) for g in extra_globs)
