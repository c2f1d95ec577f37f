"""Report images shared by the comparisons: sRGB frames, heat maps, the contact sheet, PNGs and the error-time plot."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from fourtex.analysis.results import SHORT
from fourtex.analysis.rows import REFERENCE_ROW
from fourtex.io.atomic import atomic_path
from fourtex.io.colour import linear_to_srgb

__all__ = ["HEAT_SCALE", "to_srgb8", "heat_image", "heat_bar", "heat_panels", "save_png", "label_font",
           "contact_sheet", "place_labels", "pareto_figure", "pareto_plot"]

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


#: Colour bar under every heat map: at least this wide (pixels), ramp and label heights.
BAR_MIN_WIDTH, BAR_HEIGHT, BAR_LABELS = 168, 8, 24
#: Pixels between the panels of a heat map, and between the panels and the colour bar.
HEAT_GAP = 4


def heat_bar(width: int, scale: float = HEAT_SCALE) -> np.ndarray:
    """The heat maps' colour scale, ``width`` pixels wide: an "inferno" ramp over ``[0, scale]`` and its labels.

    Column ``x`` of the ramp is ``heat_image(x / (width - 1) * scale)``; under it the
    values 0, ``scale / 2`` and ``scale`` (saturated beyond) and what the colour means.
    RGB uint8, ``(BAR_HEIGHT + BAR_LABELS, width, 3)``, white background.
    """
    width = max(2, int(width))
    ramp = heat_image(np.linspace(0.0, scale, width)[None, :], scale)
    out = np.full((BAR_HEIGHT + BAR_LABELS, width, 3), 255, dtype=np.uint8)
    out[:BAR_HEIGHT] = ramp
    pil = Image.fromarray(out, "RGB")
    draw = ImageDraw.Draw(pil)
    font = label_font(10)
    ink = (30, 30, 30)
    y = BAR_HEIGHT + 1
    draw.text((0, y), "0", fill=ink, font=font)
    mid = f"{scale / 2:g}"
    draw.text(((width - draw.textlength(mid, font=font)) / 2, y), mid, fill=ink, font=font)
    top = f"{scale:g}+"
    draw.text((width - draw.textlength(top, font=font) - 1, y), top, fill=ink, font=font)
    caption = "max |render - truth|, linear"
    draw.text(((width - draw.textlength(caption, font=font)) / 2, y + 11), caption, fill=ink, font=font)
    return np.asarray(pil)


def heat_panels(errors: list, labels: list | None = None, scale: float = HEAT_SCALE, gap: int = HEAT_GAP,
                bar: bool = True) -> np.ndarray:
    """Heat maps of several (H, W) error images side by side (RGB uint8), one panel per truth, with their colour scale.

    The panels sit at the top left, ``gap`` pixels apart, each exactly :func:`heat_image`
    of its error. With ``labels`` (and more than one panel) each panel's label is written
    under it (its short name when the label is wider than the panel). With ``bar``,
    :func:`heat_bar` follows ``gap`` pixels below, as wide as the panels (at least
    ``BAR_MIN_WIDTH``); the rest is white.
    """
    imgs = [heat_image(e, scale) for e in errors]
    h, w = imgs[0].shape[:2]
    pw = len(imgs) * w + (len(imgs) - 1) * gap
    width = max(pw, BAR_MIN_WIDTH) if bar else pw
    label_h = 13 if labels and len(imgs) > 1 else 0
    height = h + label_h + (gap + BAR_HEIGHT + BAR_LABELS if bar else 0)
    out = np.full((height, width, 3), 255, dtype=np.uint8)
    for i, im in enumerate(imgs):
        out[:h, i * (w + gap): i * (w + gap) + w] = im
    if label_h:
        pil = Image.fromarray(out, "RGB")
        draw = ImageDraw.Draw(pil)
        font = label_font(11)
        for i, lab in enumerate(labels[: len(imgs)]):
            if draw.textlength(lab, font=font) > w + gap:
                lab = SHORT.get(lab, lab[:3])
            draw.text((i * (w + gap), h + 1), lab, fill=(30, 30, 30), font=font)
        out = np.asarray(pil).copy()
    if bar:
        out[h + label_h + gap:] = heat_bar(width, scale)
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


#: Offsets (points) and directions tried for a label around its point, nearest first.
_RADII = (3, 7, 12, 18, 26, 36, 48, 62, 80, 100, 125, 155, 190)
_ANGLES = tuple(np.deg2rad(a) for a in (20, -20, 160, -160, 60, -60, 120, -120, 90, -90, 0, 180))


def _overlap(a, b) -> float:
    """Area shared by two boxes ``(x0, y0, x1, y1)``."""
    return max(0.0, min(a[2], b[2]) - max(a[0], b[0])) * max(0.0, min(a[3], b[3]) - max(a[1], b[1]))


def place_labels(ax, points, labels, *, fontsize: float = 7, obstacles=()) -> list:
    """Label every point of ``ax`` legibly: no label over another label, a point or an obstacle.

    Greedy, deterministic: points left to right, each label tried at :data:`_RADII` x
    :data:`_ANGLES` around its point (in display space, so log axes are fine) and put at
    the first position inside the axes that overlaps nothing placed so far; failing that,
    at the position of least overlap. A label away from its point gets a thin leader line.
    Call after the figure's layout is final (the positions are in pixels).

    Parameters
    ----------
    points : sequence of (x, y)
        Data coordinates.
    labels : sequence of str
    obstacles : sequence of (x0, y0, x1, y1)
        Display boxes to keep clear (e.g. other text).

    Returns
    -------
    list of matplotlib.text.Annotation, in the order of ``points`` (gid ``"point-label"``).
    """
    fig = ax.figure
    renderer = fig.canvas.get_renderer()
    px = fig.dpi / 72.0
    disp = ax.transData.transform(np.asarray(points, dtype=float).reshape(-1, 2))
    box = ax.get_window_extent(renderer)
    inner = (box.x0 + 2, box.y0 + 2, box.x1 - 2, box.y1 - 2)
    mark = 3.5 * px
    taken = [tuple(o) for o in obstacles] + [(x - mark, y - mark, x + mark, y + mark) for x, y in disp]
    out: list = [None] * len(disp)
    for i in sorted(range(len(disp)), key=lambda k: (disp[k][0], disp[k][1], k)):
        x, y = disp[i]
        probe = ax.text(0, 0, labels[i], fontsize=fontsize)
        ext = probe.get_window_extent(renderer)
        probe.remove()
        w, h = ext.width, ext.height
        best, least = None, None
        for r in _RADII:
            for a in _ANGLES:
                c, s_ = np.cos(a), np.sin(a)
                ox, oy = x + r * px * c, y + r * px * s_
                x0 = ox if c > 0.2 else (ox - w if c < -0.2 else ox - w / 2)
                y0 = oy if s_ > 0.2 else (oy - h if s_ < -0.2 else oy - h / 2)
                cand = (x0, y0, x0 + w, y0 + h)
                if cand[0] < inner[0] or cand[1] < inner[1] or cand[2] > inner[2] or cand[3] > inner[3]:
                    continue
                ov = sum(_overlap(cand, t) for t in taken)
                if ov == 0:
                    best = (cand, r)
                    break
                if least is None or ov < least[0]:
                    least = (ov, cand, r)
            if best is not None:
                break
        if best is None:
            best = (least[1], least[2]) if least is not None else ((x, y, x + w, y + h), 0)
        cand, r = best
        taken.append(cand)
        ann = ax.annotate(labels[i], xy=points[i], xytext=(cand[0] - x, cand[1] - y), textcoords="offset pixels",
                          ha="left", va="bottom", fontsize=fontsize, annotation_clip=False,
                          arrowprops=dict(arrowstyle="-", lw=0.5, color="0.45", shrinkA=0, shrinkB=2)
                          if r >= 12 else None)
        ann.set_gid("point-label")
        out[i] = ann
    return out


def pareto_figure(rows: list, *, truths: list | None = None,
                  xlabel: str = "filtering time over the scene's lookups, s (median)"):
    """The Pareto figure: error (RMSE) versus time, log axes, every row labelled without overlaps.

    ``rows``: measured rows (:class:`fourtex.analysis.results.Row`): ``label``, ``seconds``,
    ``rmse`` and ``spec`` (filter name, precision); with ``truths`` (names), one panel per
    truth, each plotting ``row.metric("rmse", truth)``. A row with RMSE 0 (that panel's
    reference) is drawn as a dashed vertical line; the other references as dotted lines.
    Labels are placed by :func:`place_labels` once the layout is final. Returns the figure.
    """
    import matplotlib  # deferred: matplotlib costs 0.5 s to import and only plots need it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = list(truths) if truths else [None]
    fig, axes = plt.subplots(1, len(panels), figsize=(8 * len(panels), 6), dpi=110, squeeze=False)
    colours = {"trilinear": "tab:blue", "ewa": "tab:green", "fourier": "tab:orange"}
    todo = []
    for ax, truth in zip(axes[0], panels, strict=True):
        def err(r, truth=truth):
            return r.rmse if truth is None else r.metric("rmse", truth)

        is_ref = [r for r in rows if getattr(r, "extra", {}).get("truth") is not None]
        pts = [r for r in rows if err(r) > 0 and r.seconds > 0 and r not in is_ref]
        for r in pts:
            name = r.spec.filter_name
            c = colours.get(name, "tab:purple" if name.startswith("oiio") else "tab:gray")
            ax.scatter([r.seconds], [err(r)], color=c, s=22, marker="s" if r.spec.precision == "float32" else "o",
                       zorder=3)
        refs = []
        for r in rows:
            if r.seconds > 0 and (err(r) == 0 or r in is_ref):
                own = err(r) == 0
                ax.axvline(r.seconds, color="black", lw=0.8, ls="--" if own else ":")
                refs.append(ax.annotate(f"{r.label}" + (" (ground truth)" if own else f" (RMSE {err(r):.3g})"),
                                        (r.seconds, 1), xycoords=("data", "axes fraction"), xytext=(-4, -12),
                                        textcoords="offset points", fontsize=7, ha="right", rotation=90, va="top"))
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.margins(0.12, 0.18)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("RMSE vs reference (linear light)" if truth is None
                      else f"RMSE vs the {truth} truth (linear light)")
        ax.set_title("error versus time (squares: float32)" + ("" if truth is None else f" — {truth} truth"))
        ax.grid(True, which="both", alpha=0.3)
        todo.append((ax, [(r.seconds, err(r)) for r in pts], [r.label for r in pts], refs))
    fig.tight_layout()
    fig.canvas.draw()  # the layout and the log limits are final: labels can be placed in pixels
    renderer = fig.canvas.get_renderer()
    for ax, points, labels, refs in todo:
        boxes = [tuple(t.get_window_extent(renderer).extents) for t in refs]
        place_labels(ax, points, labels, obstacles=boxes)
    return fig


def pareto_plot(rows: list, path: Path, *, truths: list | None = None,
                xlabel: str = "filtering time over the scene's lookups, s (median)") -> None:
    """Write :func:`pareto_figure` to ``path`` as a PNG, atomically."""
    import matplotlib.pyplot as plt  # deferred: matplotlib is heavy (pareto_figure has imported it already)

    fig = pareto_figure(rows, truths=truths, xlabel=xlabel)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", metadata={"Software": None})
    plt.close(fig)
