"""Report images shared by the comparisons: sRGB frames, error heat maps, PNG writing and the error-versus-time plot."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageFont

from fourtex.io.atomic import atomic_path
from fourtex.io.colour import linear_to_srgb

__all__ = ["HEAT_SCALE", "to_srgb8", "heat_image", "save_png", "label_font", "pareto_plot"]

#: Heat maps show ``|render - reference|`` (max over channels, linear light) on a fixed
#: scale ``[0, HEAT_SCALE]`` (matplotlib "inferno"); larger errors saturate.
HEAT_SCALE = 0.1


def to_srgb8(image: np.ndarray) -> np.ndarray:
    """A linear (H, W[, C]) frame as sRGB uint8 (H, W, 3); alpha dropped, grey repeated."""
    img = np.asarray(image, dtype=np.float64)
    if img.ndim == 2:
        img = img[:, :, None]
    c = img.shape[2]
    if c in (2, 4):
        img = img[:, :, :-1]  # composited frames carry no alpha; drop it if present
    if img.shape[2] == 1:
        img = np.repeat(img, 3, axis=2)
    img = linear_to_srgb(np.clip(img[:, :, :3], 0.0, 1.0))
    return np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)


def heat_image(error: np.ndarray, scale: float = HEAT_SCALE) -> np.ndarray:
    """``error`` (H, W) mapped through "inferno" on ``[0, scale]`` to RGB uint8 (H, W, 3)."""
    from matplotlib import colormaps  # deferred: matplotlib is heavy and only heat maps need it

    x = np.clip(np.asarray(error, dtype=np.float64) / scale, 0.0, 1.0)
    rgb = colormaps["inferno"](x)[:, :, :3]
    return np.clip(np.rint(rgb * 255.0), 0, 255).astype(np.uint8)


def save_png(path: Path, rgb8: np.ndarray) -> None:
    """Write an RGB uint8 image as PNG, atomically."""
    with atomic_path(path) as tmp:
        Image.fromarray(rgb8, "RGB").save(tmp, format="PNG")


def label_font(size: int):
    """Pillow's default font at ``size`` (a bitmap font on Pillow < 10.1)."""
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: bitmap font only
        return ImageFont.load_default()


def pareto_plot(rows: list, path: Path) -> None:
    """Error (RMSE) versus filtering time, log axes, one labelled point per row.

    ``rows``: measured rows (:class:`fourtex.analysis.compare.Row`): ``label``, ``seconds``,
    ``rmse`` and ``spec`` (filter name, precision). A row with RMSE 0 (the reference) is
    drawn as a dashed vertical line.
    """
    import matplotlib  # deferred: matplotlib costs 0.5 s to import and only plots need it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 6), dpi=110)
    pts = [r for r in rows if r.rmse > 0 and r.seconds > 0]
    colours = {"trilinear": "tab:blue", "ewa": "tab:green", "fourier": "tab:orange"}
    for i, r in enumerate(pts):
        c = colours.get(r.spec.filter_name, "tab:purple" if r.spec.filter_name.startswith("oiio") else "tab:gray")
        ax.scatter([r.seconds], [r.rmse], color=c, s=22, marker="s" if r.spec.precision == "float32" else "o")
        ax.annotate(r.label, (r.seconds, r.rmse), textcoords="offset points", xytext=(4, 3 if i % 2 == 0 else -9), fontsize=7)
    for r in rows:
        if r.rmse == 0 and r.seconds > 0:
            ax.axvline(r.seconds, color="black", lw=0.8, ls="--")
            ax.annotate(f"{r.label} (ground truth)", (r.seconds, 1), xycoords=("data", "axes fraction"),
                        xytext=(-4, -12), textcoords="offset points", fontsize=7, ha="right", rotation=90,
                        va="top")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("filtering time over the scene's lookups, s (median)")
    ax.set_ylabel("RMSE vs reference (linear light)")
    ax.set_title("error versus time (squares: float32)")
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", metadata={"Software": None})
    plt.close(fig)
