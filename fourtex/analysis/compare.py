"""The public face of ``fourtex compare`` in Python: rows, the engine, results and reports (docs/design.md §9).

Nothing is defined here; each name lives in one module (docs/architecture.md):

* rows and the row tables, :func:`register_rows`: :mod:`fourtex.analysis.rows`;
* the engine (:func:`compare_scene` for texture filters, ``measure_rows`` for every
  suite), :data:`PEERS`: :mod:`fourtex.analysis.measure`;
* measured rows, noise floors and ties: :mod:`fourtex.analysis.results`;
* the report files (:func:`write_report`): :mod:`fourtex.analysis.report`, images in
  :mod:`fourtex.analysis.plots`;
* the texture suite (its rows, notes, sweeps, :func:`write_texture_report`):
  :mod:`fourtex.analysis.texture_compare`; the bump and depth-of-field suites in
  :mod:`fourtex.analysis.bump_compare` and :mod:`fourtex.analysis.dof_compare`.

A typical session::

    from fourtex.analysis.compare import RowSpec, compare_scene, write_texture_report
    rows = compare_scene(scene, rows=[RowSpec("ewa", "ewa")], runs=1, frames=2)
    write_texture_report(rows, "out/cmp", scene_name="mine")
"""

from __future__ import annotations

from fourtex.analysis.measure import PEERS, compare_scene, measure_rows, measured_row, truth_metrics
from fourtex.analysis.metrics import flicker, max_error, psnr, rmse
from fourtex.analysis.plots import HEAT_SCALE
from fourtex.analysis.report import SuiteReport, heat_filename, write_report
from fourtex.analysis.results import TIE_FLOORS, Row, TruthMetrics, noise_floors, ties, truth_names
from fourtex.analysis.rows import (
    BANDLIMITED_ROW,
    REFERENCE_ROW,
    TRUTHS,
    RowContext,
    RowSpec,
    register_rows,
    select_rows,
    unregister_rows,
)
from fourtex.analysis.texture_compare import (
    HARSHNESS_SWEEP,
    N_SWEEP,
    default_rows,
    row_notes,
    write_texture_report,
)

__all__ = [
    "RowSpec", "RowContext", "Row", "REFERENCE_ROW", "BANDLIMITED_ROW", "TRUTHS", "TruthMetrics", "TIE_FLOORS",
    "N_SWEEP", "HARSHNESS_SWEEP", "HEAT_SCALE", "PEERS", "default_rows", "register_rows", "unregister_rows",
    "select_rows", "row_notes", "compare_scene", "measure_rows", "measured_row", "truth_metrics", "noise_floors",
    "ties", "truth_names", "heat_filename", "SuiteReport", "write_report", "write_texture_report", "rmse", "psnr",
    "max_error", "flicker",
]
