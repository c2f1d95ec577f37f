"""Measured compare rows: the result model, the truths' noise floors and the ties they imply (docs/ground-truths.md).

Every suite's engine returns a list of :class:`Row`, the truths first. A truth row
carries its convergence in ``extra`` (``truth``, ``noise_floor``, ...); two rows whose
RMSEs against a truth differ by less than :data:`TIE_FLOORS` of its noise floor are
*tied* under it (by the triangle inequality either could be the better one against
the exact truth).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fourtex.analysis.rows import RowSpec, jsonable

__all__ = ["TruthMetrics", "Row", "TIE_FLOORS", "SHORT", "truth_names", "noise_floors", "ties", "tie_order", "fmt"]

#: Two rows whose RMSEs differ by less than this many noise floors are reported as tied.
TIE_FLOORS = 2.0
#: Short names of the truths in table headers.
SHORT = {"bilinear": "bil", "bandlimited": "bl"}


@dataclass(frozen=True)
class TruthMetrics:
    """A row's error against one ground truth (linear light, over the measured pixels)."""

    rmse: float
    psnr: float
    max_error: float
    flicker: float


@dataclass
class Row:
    """One measured row.

    Attributes
    ----------
    spec : RowSpec
    seconds : float
        Median time of the row's timed work over all runs (what is timed is the suite's choice).
    run_seconds : list of float
    rmse, psnr, max_error, flicker : float
        Against the primary truth, linear light, over the measured pixels (``psnr`` is
        ``inf`` for the truth itself).
    pixels : int
        Pixels measured per frame.
    image : ndarray (H, W, C)
        The composed frame (linear, premultiplied).
    error : ndarray (H, W)
        ``max_c |image - primary truth|``.
    mask : ndarray (H, W) bool
        The pixels the metrics cover.
    extra : dict
        E.g. the reference's sample statistics; a truth row also holds its
        ``noise_floor`` (RMS of the per-pixel error estimate over the measured pixels),
        ``max_error_estimate`` and ``unconverged`` pixels.
    truths : dict
        Truth name -> :class:`TruthMetrics`, the primary truth (``rmse`` ... above) first.
    errors : dict
        Truth name -> (H, W) ``max_c |image - that truth|``.
    """

    spec: RowSpec
    seconds: float
    run_seconds: list
    rmse: float
    psnr: float
    max_error: float
    flicker: float
    pixels: int
    image: np.ndarray
    error: np.ndarray
    mask: np.ndarray
    extra: dict = field(default_factory=dict)
    truths: dict = field(default_factory=dict)
    errors: dict = field(default_factory=dict)

    @property
    def label(self) -> str:
        return self.spec.label

    def metric(self, name: str, truth: str | None = None) -> float:
        """``rmse``/``psnr``/``max_error``/``flicker`` against ``truth`` (default the primary)."""
        if truth is None or truth not in self.truths:
            return getattr(self, name)
        return getattr(self.truths[truth], name)

    def to_json(self) -> dict:
        """The row as JSON-ready data (``psnr`` null when infinite)."""
        return {
            "label": self.spec.label,
            "filter": self.spec.filter_name,
            "params": self.spec.params(),
            "sweeps": list(self.spec.sweeps),
            "seconds": self.seconds,
            "run_seconds": list(self.run_seconds),
            "rmse": self.rmse,
            "psnr": self.psnr if math.isfinite(self.psnr) else None,
            "max_error": self.max_error,
            "flicker": self.flicker,
            **{f"{k}_{name}": (v if math.isfinite(v) else None) if k == "psnr" else v
               for name, m in list(self.truths.items())[1:]
               for k, v in (("rmse", m.rmse), ("psnr", m.psnr), ("max_error", m.max_error),
                            ("flicker", m.flicker))},
            "pixels": self.pixels,
            **({"extra": jsonable(self.extra)} if self.extra else {}),
        }


def truth_names(rows: list[Row]) -> list[str]:
    """The truths every row was measured against, primary first."""
    return list(rows[0].truths) if rows and rows[0].truths else []


def noise_floors(rows: list[Row]) -> dict:
    """Truth name -> noise floor (RMS per-pixel error estimate of that truth's reference row)."""
    out = {}
    for r in rows:
        name = r.extra.get("truth")
        if name is not None:
            out[name] = float(r.extra.get("noise_floor", math.nan))
    return out


def ties(rows: list[Row], truth: str, floor: float) -> dict:
    """Row index -> indices of the other rows whose RMSE (against ``truth``) is within ``TIE_FLOORS * floor``.

    Truth rows are left out (their own RMSE is 0 by definition).
    """
    if not (floor > 0 and math.isfinite(floor)):
        return {}
    idx = [i for i, r in enumerate(rows) if "truth" not in r.extra]
    out = {}
    for i in idx:
        near = [j for j in idx if j != i and abs(rows[i].metric("rmse", truth) - rows[j].metric("rmse", truth))
                < TIE_FLOORS * floor]
        if near:
            out[i] = near
    return out


def tie_order(a: Row, b: Row, truth: str, floor: float) -> str:
    """``"≈"`` when ``a`` and ``b`` tie under ``truth`` (RMSEs within TIE_FLOORS floors), else ``"<"`` or ``">"``."""
    ra, rb = a.metric("rmse", truth), b.metric("rmse", truth)
    return "≈" if abs(ra - rb) < TIE_FLOORS * floor else ("<" if ra < rb else ">")


def fmt(x, digits: int = 5) -> str:
    """A metric for a table: ``—`` for None or NaN, ``∞`` for infinity, else ``digits`` significant digits."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if math.isinf(x):
        return "∞"
    return f"{x:.{digits}g}"
