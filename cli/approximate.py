"""``fourtex approximate``: rebuild an image from its top-n frequencies (thesis appendix A)."""

from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path

import click
import numpy as np
from PIL import Image, ImageDraw, ImageFont
from tqdm import tqdm

from fourtex.analysis.approximate import iter_approximations, rank_frequencies
from fourtex.cli.common import fail, interactive
from fourtex.core.errors import FourtexError
from fourtex.io.atomic import atomic_path
from fourtex.io.colour import linear_to_srgb
from fourtex.io.images import read_image, write_image

DEFAULT_FREQUENCIES = "10,25,50,100,250,500,1000,2500,5000"

#: Files written into the output folder.
OUTPUTS = ("contact_sheet.png", "approximate.json", "approximate.md", "error_vs_n.png")


def parse_counts(text: str) -> list[int]:
    """``"10,25,50"`` -> ``[10, 25, 50]``; integers >= 0, at least one."""
    parts = [p.strip() for p in str(text).split(",") if p.strip()]
    if not parts:
        raise ValueError("give at least one frequency count, e.g. 10,100,1000")
    out = []
    for p in parts:
        if not re.fullmatch(r"\d+", p):
            raise ValueError(f"{p!r} is not a non-negative integer")
        out.append(int(p))
    return out


def parse_crop(text: str | None):
    """``"WxH"`` or ``"WxH+X+Y"`` -> ``(w, h, x, y)``; None passes through."""
    if text is None:
        return None
    m = re.fullmatch(r"\s*(\d+)[xX](\d+)(?:\+(\d+)\+(\d+))?\s*", text)
    if not m or int(m[1]) < 1 or int(m[2]) < 1:
        raise ValueError(f"{text!r} is not WxH or WxH+X+Y with W, H >= 1")
    return int(m[1]), int(m[2]), int(m[3] or 0), int(m[4] or 0)


def _counts_callback(ctx, param, value):
    try:
        return parse_counts(value)
    except ValueError as e:
        raise click.BadParameter(str(e)) from None


def _crop_callback(ctx, param, value):
    try:
        return parse_crop(value)
    except ValueError as e:
        raise click.BadParameter(str(e)) from None


@click.command("approximate")
@click.argument("image", type=click.Path(dir_okay=False))
@click.option("-o", "--output", "out", required=True, type=click.Path(file_okay=False),
              help="Output folder (created): contact_sheet.png, approximate.json/.md, error_vs_n.png.")
@click.option("--frequencies", "counts", default=DEFAULT_FREQUENCIES, show_default=True,
              callback=_counts_callback, metavar="N,N,...",
              help="Numbers of frequencies to keep (one real cosine pair k/-k counts once; DC counts).")
@click.option("--colorspace", type=click.Choice(["auto", "srgb", "linear"]), default="auto", show_default=True,
              help="auto: 8/16-bit files are sRGB, float files linear.")
@click.option("--crop", default=None, callback=_crop_callback, metavar="WxH[+X+Y]",
              help="Use only this region of the image (e.g. 128x128 for the thesis's size).")
@click.option("--images", "save_images", is_flag=True, help="Also write each reconstruction as approx_nNNNNN.png.")
@click.option("-q", "--quiet", is_flag=True, help="No progress and no summary (also the default when piped).")
def approximate(image, out, counts, colorspace, crop, save_images, quiet):
    """Rebuild IMAGE from its strongest n frequencies, for each n.

    Frequencies are ranked by luminance-weighted amplitude (the thesis's
    magnitude rule); errors are in linear light with peak 1. Exit status: 0 ok,
    1 unreadable image (the message names the file), 2 usage error.

    \b
    Example:
      fourtex approximate samples/textures/brick.png --crop 128x128 -o out/approx
    """
    try:
        img = read_image(image, colorspace=colorspace)
    except FourtexError as e:
        fail(str(e), 1)
    px = img.pixels
    if crop is not None:
        cw, ch, cx, cy = crop
        h, w = px.shape[:2]
        if cx + cw > w or cy + ch > h:
            raise click.BadParameter(f"{cw}x{ch}+{cx}+{cy} does not fit in the {w}x{h} image", param_hint="--crop")
        px = px[cy : cy + ch, cx : cx + cw]
    h, w, nch = px.shape
    chatty = not quiet and sys.stdout.isatty()
    ranked = rank_frequencies(px, alpha_channel=img.alpha_channel)
    rows, tiles = [], []

    bar = tqdm(total=len(counts), unit="n", disable=quiet or not interactive(), leave=False, dynamic_ncols=True)
    out = Path(out)
    try:
        for res in iter_approximations(px, counts, ranked=ranked, alpha_channel=img.alpha_channel):
            rows.append(res)
            tiles.append(_display(res.image, img.alpha_channel))
            if save_images:

                write_image(out / f"approx_n{res.n:05d}.png", res.image)
            bar.update(1)
        bar.close()
        meta = dict(image=str(image), width=w, height=h, channels=nch, colorspace=img.colorspace,
                    crop=None if crop is None else "{}x{}+{}+{}".format(*crop),
                    frequencies_total=ranked.total, coefficients_total=w * h,
                    setup_seconds=ranked.seconds)
        report = _report(meta, rows)
        _write_text(out / "approximate.json", json.dumps(report, indent=2) + "\n")
        _write_text(out / "approximate.md", _markdown(meta, rows))
        _save_png(_contact_sheet(_display(px, img.alpha_channel), tiles, rows, meta), out / "contact_sheet.png")
        _plot(rows, meta, out / "error_vs_n.png")
    except OSError as e:
        fail(f"{e.filename or out}: cannot write output ({e.strerror or e})", 1)
    if chatty:
        click.echo(_markdown(meta, rows), nl=False)
        click.echo(f"\nwrote {', '.join(str(out / n) for n in OUTPUTS)}")


# ----------------------------------------------------------------------------- reports

def _report(meta: dict, rows) -> dict:
    return {
        **meta,
        "counting": "one frequency = one real cosine (pair k, -k; self-conjugate k alone); DC counts",
        "ranking": "luminance-weighted amplitude a_k (Rec. 709 for RGB, alpha unweighted); "
                   "ties: smaller |k|^2, then kx, then ky",
        "error": "linear light, all channels; PSNR peak 1",
        "results": [r.to_dict() for r in rows],
    }


def _markdown(meta: dict, rows) -> str:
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


def _plot(rows, meta, path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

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
    from matplotlib.ticker import FixedLocator, FormatStrFormatter, NullLocator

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
    with _atomic(path) as tmp:
        fig.savefig(tmp, format="png")


def _rmse_to_psnr(x):
    return -20.0 * np.log10(np.maximum(x, 1e-300))


def _psnr_to_rmse(p):
    return 10.0 ** (-np.asarray(p) / 20.0)


# ------------------------------------------------------------------------ contact sheet

_CHECKER = (0.18, 0.35)  # linear greys of the checkerboard shown under transparency


def _display(px: np.ndarray, alpha_channel: int) -> np.ndarray:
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


def _contact_sheet(original8, tiles8, rows, meta):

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
    for i, (im, (l1, l2)) in enumerate(zip(ims, labels)):
        x0 = 8 + (i % cols) * cw
        y0 = head + (i // cols) * chh
        sheet.paste(im, (x0, y0))
        draw.text((x0, y0 + im.size[1] + 4), l1, fill=(0, 0, 0), font=font)
        draw.text((x0, y0 + im.size[1] + 19), l2, fill=(70, 70, 70), font=font)
    return sheet


# --------------------------------------------------------------------------- atomic I/O

def _atomic(path: Path):

    return atomic_path(path)


def _write_text(path: Path, text: str) -> None:
    with _atomic(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def _save_png(im, path: Path) -> None:
    with _atomic(path) as tmp:
        im.save(tmp, format="PNG")
