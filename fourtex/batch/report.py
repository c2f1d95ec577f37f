"""The batch report (one JSON document, the same for ``preprocess`` and ``sbm``) and the summary line.

Report (docs/batch.md)::

    {"format": "fourtex-batch-report", "version": 1, "command": "preprocess",
     "fourtex_version": "0.2.0", "executor": "local", "shard": [2, 4] | null,
     "output": "out", "params": {...}, "summary": {"ok": 3, "rebuilt": 0, "skipped": 1,
     "failed": 0, "interrupted": 0}, "seconds": 4.2, "textures": [row, ...]}

Summary line (stderr, every run unless ``-q``)::

    preprocess: 3 ok, 0 rebuilt, 1 skipped, 0 failed in 4.2 s -> out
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
                    shard: tuple[int, int] | None = None) -> dict:
    """The report as a JSON-ready dict (see the module docstring)."""
    return {"format": REPORT_FORMAT, "version": REPORT_VERSION, "command": result.command,
            "fourtex_version": __version__, "executor": executor, "shard": list(shard) if shard else None,
            "output": str(output), "params": params, "summary": summary(result.rows),
            "seconds": result.seconds, "textures": result.rows}


def write_report(path, result: BatchResult, *, params: dict, output, executor: str = "local",
                 shard: tuple[int, int] | None = None) -> None:
    """Write the batch report (JSON) atomically."""
    doc = report_document(result, params=params, output=output, executor=executor, shard=shard)
    atomic_write(path, json.dumps(doc, indent=1, default=str) + "\n")


def summary_line(result: BatchResult, output, *, shard: tuple[int, int] | None = None) -> str:
    """``preprocess: 3 ok, 0 rebuilt, 1 skipped, 0 failed in 4.2 s -> out`` (plus shard and interruptions)."""
    c = summary(result.rows)
    text = (f"{result.command}: {c['ok']} ok, {c['rebuilt']} rebuilt, {c['skipped']} skipped, "
            f"{c['failed']} failed")
    if c["interrupted"]:
        text += f", {c['interrupted']} interrupted"
    text += f" in {result.seconds:.2f} s -> {show_path(output)}"
    if shard:
        text += f" (shard {shard[0]}/{shard[1]})"
    return text


def interrupted_line(result: BatchResult) -> str:
    """What a stopped run says: how many outputs it wrote and how many it left."""
    c = summary(result.rows)
    return (f"interrupted by {result.interrupted}: {result.written} written, {c['interrupted']} not started "
            f"(outputs are complete or absent; run again to finish)")
