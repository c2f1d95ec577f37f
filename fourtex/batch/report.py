"""The batch report: one JSON document with the parameters, a summary by status and one row per texture."""

from __future__ import annotations

import json
from pathlib import Path

from fourtex.io.atomic import atomic_path


def write_report(path, rows: list[dict], *, params: dict) -> None:
    """Write the batch report (JSON) atomically."""
    summary = {s: sum(1 for r in rows if r["status"] == s) for s in ("ok", "skipped", "failed")}
    doc = {"params": params, "summary": summary, "textures": rows}
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(doc, indent=1, default=str) + "\n")
