"""Sweep files of the compare reports: JSON documents, matplotlib figures and their axes style, written atomically."""

from __future__ import annotations

import json
from pathlib import Path

from fourtex.io.atomic import atomic_path

__all__ = ["write_json", "save_figure", "style_sweep_axes"]


def write_json(path: Path, data) -> Path:
    """Write ``data`` as indented JSON (NaN allowed: a sweep point may have no mask pixels); returns ``path``."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2, allow_nan=True) + "\n")
    return path


def save_figure(fig, path: Path) -> Path:
    """Save the matplotlib figure ``fig`` as a PNG at ``path`` and close it; returns ``path``.

    The PNG carries no ``Software`` tag, so its bytes do not depend on the matplotlib version.
    """
    import matplotlib.pyplot as plt  # deferred: only plots need matplotlib (the caller has imported it already)

    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", metadata={"Software": None})
    plt.close(fig)
    return path


def style_sweep_axes(ax, xlabel: str, ylabel: str) -> None:
    """The sweep plots' axes: log2 x axis, labels, a grid on both tick kinds and a small legend."""
    ax.set_xscale("log", base=2)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
