"""Compare suites: which comparison ``fourtex compare`` runs on a scene.

A suite decides from the scene whether it applies (a bump suite needs a normal map,
a depth-of-field suite a lens), runs its rows, and writes its report. The texture
suite applies to every scene; among the suites that apply, the one with the highest
``priority`` runs. A suite module registers itself in :data:`SUITES` and is listed
in :mod:`fourtex.analysis` (docs/architecture.md, "Adding compare rows or a suite").
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from fourtex.core.registry import Registry

__all__ = ["Suite", "SUITES", "suite_for"]


@dataclass(frozen=True)
class Suite:
    """One kind of comparison.

    Attributes
    ----------
    name : str
    priority : int
        Higher wins when several suites apply.
    applies : callable
        ``applies(scene) -> bool``.
    run : callable
        ``run(scene, *, runs, frames, quick, rows=None, progress=None) -> result``; ``rows``
        (a list of the suite's rows) replaces its row table's; ``progress`` as in
        :func:`fourtex.analysis.measure.measure_rows`; ``result.rows`` is the list of
        measured rows (:class:`fourtex.analysis.results.Row`, the truths first), and
        ``result.messages`` (optional) one-line notes the command prints.
    write : callable
        ``write(result, out_dir, *, scene_name, runs, frames) -> list of written paths``.
    rows : RowTable, optional
        The suite's row table (:mod:`fourtex.analysis.rows`): what ``run`` measures by
        default and what ``fourtex compare --rows`` selects from.
    """

    name: str
    priority: int
    applies: Callable
    run: Callable
    write: Callable
    rows: Any = None


#: name -> Suite.
SUITES: Registry = Registry("compare suite")


def suite_for(scene) -> Suite:
    """The applicable suite of highest priority (ValueError when none applies)."""
    fits = [s for _, s in SUITES.loaded() if s.applies(scene)]
    if not fits:
        raise ValueError(f"no compare suite applies to this scene (registered: {', '.join(SUITES.names())})")
    return max(fits, key=lambda s: (s.priority, s.name))
