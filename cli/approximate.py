"""``fourtex approximate``: rebuild an image from its top-n frequencies (thesis appendix A)."""

from __future__ import annotations

import re
import sys
import time
from pathlib import Path

import click
from tqdm import tqdm

from fourtex.analysis.approximate import iter_approximations, rank_frequencies
from fourtex.analysis.approximate_report import OUTPUTS, display_image, markdown, write_report
from fourtex.batch.cleanup import remove_temporaries
from fourtex.cli.common import check_output_dir, fail, handle_errors, interactive, max_pixels_option
from fourtex.core.errors import FourtexError, show_path
from fourtex.io.atomic import atomic_group
from fourtex.io.images import read_image, write_image

DEFAULT_FREQUENCIES = "10,25,50,100,250,500,1000,2500,5000"
#: Largest frequency count (counts above an image's frequencies keep all of them) and
#: the most counts one run takes (each is one reconstruction and one contact-sheet tile).
MAX_COUNT = 1 << 40
MAX_COUNTS = 256


def parse_counts(text: str) -> list[int]:
    """``"10,25,50"`` -> ``[10, 25, 50]``; integers >= 0, at least one."""
    parts = [p.strip() for p in str(text).split(",") if p.strip()]
    if not parts:
        raise ValueError("give at least one frequency count, e.g. 10,100,1000")
    out = []
    for p in parts:
        if not re.fullmatch(r"\d+", p):
            raise ValueError(f"{p!r} is not a non-negative integer")
        if len(p) > 12 or int(p) > MAX_COUNT:
            raise ValueError(f"{p} exceeds {MAX_COUNT:,} (more than any image holds)")
        out.append(int(p))
    if len(out) > MAX_COUNTS:
        raise ValueError(f"{len(out)} counts; at most {MAX_COUNTS}")
    return out


def parse_crop(text: str | None):
    """``"WxH"`` or ``"WxH+X+Y"`` -> ``(w, h, x, y)``; None passes through."""
    if text is None:
        return None
    m = re.fullmatch(r"\s*(\d{1,9})[xX](\d{1,9})(?:\+(\d{1,9})\+(\d{1,9}))?\s*", text)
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
@click.option("-q", "--quiet", is_flag=True, help="No progress, no table and no summary line (errors still print).")
@max_pixels_option
@handle_errors
def approximate(image, out, counts, colorspace, crop, save_images, quiet, max_pixels):
    """Rebuild IMAGE from its strongest n frequencies, for each n.

    Frequencies are ranked by luminance-weighted amplitude (the thesis's
    magnitude rule); errors are in linear light with peak 1. Exit status: 0 ok,
    1 unreadable image (the message names the file), 2 usage error, 130 interrupted
    (SIGINT, SIGTERM: no output and no temporary left).

    \b
    Example:
      fourtex approximate samples/textures/brick.png --crop 128x128 -o out/approx
    """
    check_output_dir(out)
    start = time.perf_counter()
    # Temporaries a killed run left for these outputs (SIGKILL; SIGINT and SIGTERM clean up themselves).
    remove_temporaries([Path(out) / n for n in OUTPUTS] + [Path(out) / f"approx_n{n:05d}.png" for n in counts],
                       older_than=time.time())
    try:
        img = read_image(image, colorspace=colorspace, max_pixels=max_pixels)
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
        with atomic_group():  # every output, or none
            for res in iter_approximations(px, counts, ranked=ranked, alpha_channel=img.alpha_channel):
                rows.append(res)
                tiles.append(display_image(res.image, img.alpha_channel))
                if save_images:
                    write_image(out / f"approx_n{res.n:05d}.png", res.image)
                bar.update(1)
            bar.close()
            meta = dict(image=show_path(image), width=w, height=h, channels=nch, colorspace=img.colorspace,
                        crop=None if crop is None else "{}x{}+{}+{}".format(*crop),
                        frequencies_total=ranked.total, coefficients_total=w * h,
                        setup_seconds=ranked.seconds)
            written = write_report(out, meta, rows, display_image(px, img.alpha_channel), tiles)
    except OSError as e:
        fail(f"{e.filename or out}: cannot write output ({e.strerror or e})", 1)
    except FourtexError as e:
        fail(f"cannot write output: {e}", 1)
    if chatty:  # the table for a person at a terminal; the summary line in every run
        click.echo(markdown(meta, rows), nl=False)
        click.echo(f"\nwrote {', '.join(str(p) for p in written)}")
    if not quiet:
        best = rows[-1] if rows else None
        tail = f"; n={best.n}: rmse {best.rmse:.3e}" if best is not None else ""
        click.echo(f"approximate: {w}x{h}, {len(rows)} counts in {time.perf_counter() - start:.2f} s{tail} "
                   f"-> {show_path(out)}", err=True)
