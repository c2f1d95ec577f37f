"""Report images shared by the comparisons: sRGB frames, heat maps, the contact sheet, PNGs and the error-time plot."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from fourtex.analysis.rows import REFERENCE_ROW
from fourtex.io.atomic import atomic_path
from fourtex.io.colour import linear_to_srgb

__all__ = ["HEAT_SCALE", "to_srgb8", "heat_image", "heat_panels", "save_png", "label_font", "contact_sheet",
           "pareto_plot"]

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


def heat_panels(errors: list, labels: list | None = None, scale: float = HEAT_SCALE, gap: int = 4) -> np.ndarray:
    """Heat maps of several (H, W) error images side by side (RGB uint8), one panel per truth.

    A single image gives exactly :func:`heat_image`. With ``labels`` each panel gets its
    label in its top-left corner (white on a dark strip); panels are ``gap`` pixels apart.
    """
    imgs = [heat_image(e, scale) for e in errors]
    if len(imgs) == 1:
        return imgs[0]
    h, w = imgs[0].shape[:2]
    out = np.full((h, len(imgs) * w + (len(imgs) - 1) * gap, 3), 255, dtype=np.uint8)
    for i, im in enumerate(imgs):
        out[:, i * (w + gap): i * (w + gap) + w] = im
    if labels:
        pil = Image.fromarray(out, "RGB")
        draw = ImageDraw.Draw(pil)
        font = label_font(max(8, min(12, h // 4)))
        for i, lab in enumerate(labels[: len(imgs)]):
            x = i * (w + gap) + 1
            draw.rectangle([x, 0, x + 6 * len(lab) + 2, 12], fill=(0, 0, 0))
            draw.text((x + 1, 0), lab, fill=(255, 255, 255), font=font)
        out = np.asarray(pil)
    return out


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


def contact_sheet(rows: list, *, columns: int = 5, tile: int = 256) -> np.ndarray:
    """All rows' images (sRGB) in a grid, each labelled; RGB uint8.

    ``rows``: measured rows (``image``, ``label``, ``rmse``), the reference first (labelled
    without its RMSE). Tiles are scaled to about ``tile`` pixels on their long side
    (nearest-neighbour enlargement by an integer factor for small renders, box
    reduction for large ones).
    """
    H, W = rows[0].image.shape[:2]
    if max(W, H) > tile:
        f = tile / max(W, H)
        tw, th = max(1, round(W * f)), max(1, round(H * f))
    else:
        k = max(1, tile // max(W, H))
        tw, th = W * k, H * k
    font = label_font(13)
    strip = 18
    cols = max(1, min(columns, len(rows)))
    nrows = -(-len(rows) // cols)
    pad = 4
    tw_ = max(tw, 120)
    sheet = Image.new("RGB", (cols * (tw_ + pad) + pad, nrows * (th + strip + pad) + pad), (24, 24, 24))
    draw = ImageDraw.Draw(sheet)
    for i, row in enumerate(rows):
        img = Image.fromarray(to_srgb8(row.image), "RGB")
        img = img.resize((tw, th), Image.Resampling.NEAREST if tw >= W else Image.Resampling.BOX)
        x = pad + (i % cols) * (tw_ + pad)
        y = pad + (i // cols) * (th + strip + pad)
        sheet.paste(img, (x + (tw_ - tw) // 2, y + strip))
        label = row.label if row.spec is REFERENCE_ROW or i == 0 else f"{row.label}  {row.rmse:.4f}"
        draw.text((x + 2, y + 2), label, fill=(235, 235, 235), font=font)
    return np.asarray(sheet)


def pareto_plot(rows: list, path: Path, *, truths: list | None = None) -> None:
    """Error (RMSE) versus filtering time, log axes, one labelled point per row.

    ``rows``: measured rows (:class:`fourtex.analysis.results.Row`): ``label``, ``seconds``,
    ``rmse`` and ``spec`` (filter name, precision); with ``truths`` (names), one panel per
    truth, each plotting ``row.metric("rmse", truth)``. A row with RMSE 0 (that panel's
    reference) is drawn as a dashed vertical line; the other references as dotted lines.
    """
    import matplotlib  # deferred: matplotlib costs 0.5 s to import and only plots need it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = list(truths) if truths else [None]
    fig, axes = plt.subplots(1, len(panels), figsize=(8 * len(panels), 6), dpi=110, squeeze=False)
    colours = {"trilinear": "tab:blue", "ewa": "tab:green", "fourier": "tab:orange"}
    for ax, truth in zip(axes[0], panels):
        def err(r, truth=truth):
            return r.rmse if truth is None else r.metric("rmse", truth)

        is_ref = [r for r in rows if getattr(r, "extra", {}).get("truth") is not None]
        pts = [r for r in rows if err(r) > 0 and r.seconds > 0 and r not in is_ref]
        for i, r in enumerate(pts):
            name = r.spec.filter_name
            c = colours.get(name, "tab:purple" if name.startswith("oiio") else "tab:gray")
            ax.scatter([r.seconds], [err(r)], color=c, s=22, marker="s" if r.spec.precision == "float32" else "o")
            ax.annotate(r.label, (r.seconds, err(r)), textcoords="offset points", xytext=(4, 3 if i % 2 == 0 else -9),
                        fontsize=7)
        for r in rows:
            if r.seconds > 0 and (err(r) == 0 or r in is_ref):
                own = err(r) == 0
                ax.axvline(r.seconds, color="black", lw=0.8, ls="--" if own else ":")
                ax.annotate(f"{r.label}" + (" (ground truth)" if own else f" (RMSE {err(r):.3g})"),
                            (r.seconds, 1), xycoords=("data", "axes fraction"), xytext=(-4, -12),
                            textcoords="offset points", fontsize=7, ha="right", rotation=90, va="top")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("filtering time over the scene's lookups, s (median)")
        ax.set_ylabel("RMSE vs reference (linear light)" if truth is None else f"RMSE vs the {truth} truth (linear light)")
        ax.set_title("error versus time (squares: float32)" + ("" if truth is None else f" — {truth} truth"))
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", metadata={"Software": None})
    plt.close(fig)
