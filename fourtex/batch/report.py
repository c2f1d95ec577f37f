"""The batch report (one JSON document, the same for ``preprocess`` and ``sbm``) and the summary line.

Report (docs/batch.md)::

    {"format": "fourtex-batch-report", "version": 1, "command": "preprocess",
     "fourtex_version": "0.2.0", "executor": "local", "shard": [2, 4] | null,
     "output": "out", "params": {...}, "summary": {"ok": 3, "rebuilt": 0, "skipped": 1,
     "failed": 0, "interrupted": 0}, "seconds": 4.2, "textures": [row, ...],
     "ignored": [{"path": "in/notes.txt", "reason": "not an image extension"}, ...],
     "orphans": [{"output": "out/old.ftex", "pruned": false}, ...]}

Summary line (stderr, every run unless ``-q``)::

    preprocess: 3 ok, 0 rebuilt, 1 skipped, 0 failed in 4.2 s -> out; ignored in the input folders: 1 hidden
"""

from __future__ import annotations

import json

from fourtex import __version__
from fourtex.batch.engine import STATUSES, BatchResult
from fourtex.core.errors import show_path
from fourtex.io.atomic import atomic_write

REPORT_FORMAT = "fourtex-batch-report"
REPORT_VERSION = 1


def summary(rows: list[dict]) -> dict:
    """Rows counted by status (every status of :data:`STATUSES`, zeros included)."""
    return {s: sum(1 for r in rows if r["status"] == s) for s in STATUSES}


def report_document(result: BatchResult, *, params: dict, output, executor: str = "local",
                    shard: tuple[int, int] | None = None, ignored=(), orphans=()) -> dict:
    """The report as a JSON-ready dict (see the module docstring).

    ``ignored``: ``(path, why)`` pairs of what discovery ignored; ``orphans``:
    ``{"output", "pruned"}`` entries (:mod:`fourtex.batch.prune`).
    """
    return {"format": REPORT_FORMAT, "version": REPORT_VERSION, "command": result.command,
            "fourtex_version": __version__, "executor": executor, "shard": list(shard) if shard else None,
            "output": str(output), "params": params, "summary": summary(result.rows),
            "seconds": result.seconds, "textures": result.rows,
            "ignored": [{"path": p, "reason": why} for p, why in ignored], "orphans": list(orphans)}


def write_report(path, result: BatchResult, **fields) -> None:
    """Write the batch report (JSON) atomically; ``fields`` as :func:`report_document`."""
    atomic_write(path, json.dumps(report_document(result, **fields), indent=1, default=str) + "\n")


def ignored_text(ignored) -> str:
    """``"2 not an image extension, 1 hidden"``: ``(path, why)`` pairs counted by why, most common first."""
    counts: dict = {}
    for _, why in ignored:
        counts[why] = counts.get(why, 0) + 1
    return ", ".join(f"{n} {why}" for why, n in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


def summary_line(result: BatchResult, output, *, shard: tuple[int, int] | None = None, ignored=(),
                 orphans=()) -> str:
    """``preprocess: 3 ok, 0 rebuilt, 1 skipped, 0 failed in 4.2 s -> out`` (plus shard, interruptions,
    what discovery ignored in the input folders, and the orphans found or pruned)."""
    c = summary(result.rows)
    text = (f"{result.command}: {c['ok']} ok, {c['rebuilt']} rebuilt, {c['skipped']} skipped, "
            f"{c['failed']} failed")
    if c["interrupted"]:
        text += f", {c['interrupted']} interrupted"
    text += f" in {result.seconds:.2f} s -> {show_path(output)}"
    if shard:
        text += f" (shard {shard[0]}/{shard[1]})"
    if ignored:
        text += f"; ignored in the input folders: {ignored_text(ignored)}"
    pruned = sum(1 for o in orphans if o["pruned"])
    if pruned:
        text += f"; pruned {pruned} orphan{'s' if pruned != 1 else ''} (outputs of sources that are not inputs)"
    if len(orphans) > pruned:
        n = len(orphans) - pruned
        text += (f"; {n} orphan{'s' if n != 1 else ''} under {show_path(output)} (outputs of sources that are "
                 f"not inputs; --prune removes them)")
    return text


def interrupted_line(result: BatchResult) -> str:
    """What a stopped run says: how many outputs it wrote and how many it left."""
    c = summary(result.rows)
    return (f"interrupted by {result.interrupted}: {result.written} written, {c['interrupted']} not started "
            f"(outputs are complete or absent; run again to finish)")
