"""The report of ``fourtex approximate``: JSON, Markdown table, error-versus-n plot and contact sheet."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from fourtex.io.atomic import atomic_path, atomic_write
from fourtex.io.colour import linear_to_srgb

__all__ = ["report_json", "markdown", "error_plot", "display_image", "contact_sheet", "write_report", "OUTPUTS"]

#: Files written into the output folder.
OUTPUTS = ("contact_sheet.png", "approximate.json", "approximate.md", "error_vs_n.png")


def report_json(meta: dict, rows) -> dict:
    """The ``approximate.json`` document: the run's metadata, the conventions and one entry per n."""
    return {
        **meta,
        "counting": "one frequency = one real cosine (pair k, -k; self-conjugate k alone); DC counts",
        "ranking": "luminance-weighted amplitude a_k (Rec. 709 for RGB, alpha unweighted); "
                   "ties: smaller |k|^2, then kx, then ky",
        "error": "linear light, all channels; PSNR peak 1",
        "results": [r.to_dict() for r in rows],
    }


def markdown(meta: dict, rows) -> str:
    """The ``approximate.md`` table: n, share of all frequencies, RMSE, PSNR, max error, seconds."""
    lines = [
        f"# Top-n frequency approximation of `{meta['image']}`",
        "",
        f"{meta['width']}x{meta['height']}, {meta['channels']} channel(s), {meta['colorspace']}"
        + (f", crop {meta['crop']}" if meta["crop"] else "")
        + f"; {meta['frequencies_total']} distinct real frequencies ({meta['coefficients_total']} complex "
          f"coefficients). FFT and ranking: {meta['setup_seconds']:.4f} s.",
        "",
        "| n | of all frequencies | complex coefficients | RMSE | PSNR (dB) | max error | seconds |",
        "|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        n = f"{r.n} (capped from {r.requested})" if r.capped else f"{r.n}"
        psnr = "inf" if math.isinf(r.psnr) else f"{r.psnr:.2f}"
        lines.append(f"| {n} | {100 * r.fraction:.3f}% | {r.coefficients} ({100 * r.coefficient_fraction:.3f}%) "
                     f"| {r.rmse:.6g} | {psnr} | {r.max_error:.5g} | {r.seconds:.4f} |")
    lines += ["", "One frequency is one real cosine (a k/-k pair of DFT coefficients); DC counts as one. "
              "Errors are in linear light over all channels, PSNR with peak 1.", ""]
    return "\n".join(lines)


def error_plot(rows, meta, path: Path) -> None:
    """``error_vs_n.png``: RMSE against n on log axes, with a PSNR axis."""
    # deferred: matplotlib costs 0.5 s to import and only this plot needs it
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import FixedLocator, FormatStrFormatter, NullLocator

    pts = [(r.n, r.rmse) for r in rows if r.n > 0 and r.rmse > 0]
    fig = Figure(figsize=(6.4, 4.2), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    if pts:
        pts.sort()
        ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", color="tab:blue")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("n (frequencies kept, log scale)")
    ax.set_ylabel("RMSE (linear light)")
    ax.axvline(meta["frequencies_total"], color="grey", ls=":", lw=1)
    ax.text(meta["frequencies_total"], ax.get_ylim()[0], " all", color="grey", va="bottom", fontsize=8)
    # PSNR is -20 log10(RMSE): a relabelled copy of the log RMSE axis, ticked every 5 dB.
    sec = ax.secondary_yaxis("right", functions=(_rmse_to_psnr, _psnr_to_rmse))
    lo, hi = sorted(_rmse_to_psnr(np.array(ax.get_ylim())))
    step = 5.0 if hi - lo > 8 else 1.0
    sec.yaxis.set_major_locator(FixedLocator(np.arange(math.ceil(lo / step), math.floor(hi / step) + 1) * step))
    sec.yaxis.set_major_formatter(FormatStrFormatter("%g"))
    sec.yaxis.set_minor_locator(NullLocator())
    sec.set_ylabel("PSNR (dB, peak 1)")
    ax.grid(True, which="both", alpha=0.3)
    ax.set_title(f"{Path(meta['image']).name} {meta['width']}x{meta['height']}: error vs n", fontsize=10)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")


def _rmse_to_psnr(x):
    return -20.0 * np.log10(np.maximum(x, 1e-300))


def _psnr_to_rmse(p):
    return 10.0 ** (-np.asarray(p) / 20.0)


_CHECKER = (0.18, 0.35)  # linear greys of the checkerboard shown under transparency


def display_image(px: np.ndarray, alpha_channel: int) -> np.ndarray:
    """Linear premultiplied (H, W, C) -> sRGB uint8 (H, W, 3), transparency over a checkerboard."""
    nch = px.shape[2]
    colour = [c for c in range(nch) if c != alpha_channel]
    rgb = px[:, :, colour] if len(colour) == 3 else np.repeat(px[:, :, colour[:1]], 3, axis=2)
    if alpha_channel >= 0:
        a = np.clip(px[:, :, alpha_channel : alpha_channel + 1], 0.0, 1.0)
        y, x = np.indices(px.shape[:2])
        bg = np.where(((x // 8 + y // 8) % 2 == 0)[..., None], _CHECKER[0], _CHECKER[1])
        rgb = rgb + (1.0 - a) * bg
    return np.rint(linear_to_srgb(np.clip(rgb, 0.0, 1.0)) * 255.0).astype(np.uint8)


def _tile(rgb8: np.ndarray, side: int):
    """Scale a display image so its longer side is about ``side`` (nearest up, box down)."""
    im = Image.fromarray(rgb8, "RGB")
    w, h = im.size
    if max(w, h) < side:
        s = max(1, side // max(w, h))
        # At least 16 texels across either way, so 1xN strips stay visible.
        im = im.resize((max(w * s, 16), max(h * s, 16)), Image.NEAREST)
    elif max(w, h) > 2 * side:
        f = max(w, h) / (2 * side)
        im = im.resize((max(1, round(w / f)), max(1, round(h / f))), Image.BOX)
    return im


def contact_sheet(original8, tiles8, rows, meta):
    """The original and each reconstruction (sRGB uint8 tiles), labelled with n, share and PSNR."""

    font = ImageFont.load_default(size=12)
    ims = [_tile(original8, 160)] + [_tile(t, 160) for t in tiles8]
    labels = [("original", f"{meta['width']}x{meta['height']}")]
    for r in rows:
        psnr = "exact" if math.isinf(r.psnr) else f"PSNR {r.psnr:.1f} dB"
        labels.append((f"n = {r.n}" + (" (capped)" if r.capped else ""),
                       f"{100 * r.fraction:.2f}%  {psnr}"))
    cols = min(5, len(ims))
    cw = max(max(im.size[0] for im in ims), 150) + 12
    chh = max(im.size[1] for im in ims) + 40
    head = 28
    nrows = -(-len(ims) // cols)
    sheet = Image.new("RGB", (cols * cw + 8, head + nrows * chh + 4), (250, 250, 250))
    draw = ImageDraw.Draw(sheet)
    draw.text((8, 7), f"{Path(meta['image']).name}: top-n frequencies of {meta['frequencies_total']}",
              fill=(0, 0, 0), font=font)
    for i, (im, (l1, l2)) in enumerate(zip(ims, labels, strict=True)):
        x0 = 8 + (i % cols) * cw
        y0 = head + (i // cols) * chh
        sheet.paste(im, (x0, y0))
        draw.text((x0, y0 + im.size[1] + 4), l1, fill=(0, 0, 0), font=font)
        draw.text((x0, y0 + im.size[1] + 19), l2, fill=(70, 70, 70), font=font)
    return sheet


def write_report(out: Path, meta: dict, rows, original8, tiles8) -> list[Path]:
    """Write every file of :data:`OUTPUTS` into ``out`` (atomically); returns their paths."""
    out = Path(out)
    atomic_write(out / "approximate.json", json.dumps(report_json(meta, rows), indent=2) + "\n")
    atomic_write(out / "approximate.md", markdown(meta, rows))
    with atomic_path(out / "contact_sheet.png") as tmp:
        contact_sheet(original8, tiles8, rows, meta).save(tmp, format="PNG")
    error_plot(rows, meta, out / "error_vs_n.png")
    return [out / n for n in OUTPUTS]
