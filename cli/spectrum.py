"""``fourtex spectrum``: log-magnitude spectrum images and the radial amplitude profile."""

from __future__ import annotations

import json
import re
import sys
import time
from pathlib import Path

import click

from fourtex.analysis.spectrum_view import log_magnitude, profile_plot, radial_profile, strongest_frequencies
from fourtex.cli.common import Bounded, check_output_dir, fail, handle_errors, max_pixels_option
from fourtex.core.errors import FourtexError, show_path
from fourtex.core.params import BIN_WIDTH_RANGE, check_bin_width
from fourtex.io.atomic import atomic_group, atomic_write
from fourtex.io.images import read_image, write_image
from fourtex.preprocess.spectrum import dft2


def channel_labels(names, count: int) -> list[str]:
    """File-safe, unique channel labels: the file's names (R, G, B, A, Y, ...) or c0, c1, ..."""
    out = []
    for c in range(count):
        raw = names[c] if names is not None and c < len(names) else ""
        label = re.sub(r"[^A-Za-z0-9_-]+", "_", str(raw)).strip("_") or f"c{c}"
        while label in out:
            label = f"{label}_{c}"
        out.append(label)
    return out


@click.command("spectrum")
@click.argument("image", type=click.Path(dir_okay=False))
@click.option("-o", "--output", "out", required=True, type=click.Path(file_okay=False),
              help="Output folder (created): spectrum_<channel>.png, radial_profile.png, radial_profile.json.")
@click.option("--method", type=click.Choice(["fft", "direct"]), default="fft", show_default=True,
              help="DFT method: scipy FFT, or the exact matrix DFT (slow; for verification).")
@click.option("--colorspace", type=click.Choice(["auto", "srgb", "linear"]), default="auto", show_default=True,
              help="auto: 8/16-bit files are sRGB, float files linear.")
@click.option("--bin-width", "bin_width", type=Bounded(check_bin_width), default=None,
              help=f"Radial bin width in cycles/texel, {BIN_WIDTH_RANGE[0]:g}..{BIN_WIDTH_RANGE[1]:g} "
                   f"[default: 1/max(W, H)].")
@click.option("-q", "--quiet", is_flag=True, help="No summary line (errors still print).")
@max_pixels_option
@handle_errors
def spectrum(image, out, method, colorspace, bin_width, quiet, max_pixels):
    """Write IMAGE's centred log-magnitude spectra and radial amplitude profile.

    Spectrum images show log(1 + |F|) per channel, normalised to the channel's
    maximum, DC at pixel (W//2, H//2), frequency (kx, ky) at (W//2 + kx, H//2 + ky).
    The profile bins distinct frequencies by radial frequency in cycles/texel
    (axis Nyquist 0.5) and plots mean amplitude per bin (log y). Exit status:
    0 ok, 1 unreadable image (the message names the file), 2 usage error, 130
    interrupted (SIGINT, SIGTERM: no output and no temporary left).

    \b
    Example:
      fourtex spectrum samples/textures/fence.png -o out/fence_spectrum
    """
    check_output_dir(out)
    start = time.perf_counter()
    try:
        img = read_image(image, colorspace=colorspace, max_pixels=max_pixels)
    except FourtexError as e:
        fail(str(e), 1)
    px = img.pixels
    h, w, nch = px.shape
    labels = channel_labels(img.channel_names, nch)
    spec = dft2(px, method=method)
    logmag = log_magnitude(px, spectrum=spec)
    prof = radial_profile(px, bin_width=bin_width, alpha_channel=img.alpha_channel, spectrum=spec)
    peaks = strongest_frequencies(px, 8, alpha_channel=img.alpha_channel, spectrum=spec)
    out = Path(out)
    written = []
    try:
        with atomic_group():  # every output, or none
            for c, label in enumerate(labels):
                path = out / f"spectrum_{label}.png"
                # Display values, stored as they are (no sRGB encoding): 8-bit grey.
                write_image(path, logmag[:, :, c], encoding="linear", dtype="uint8")
                written.append(path)
            doc = {
                "image": str(image), "width": w, "height": h, "channels": labels, "colorspace": img.colorspace,
                "method": method,
                "spectrum_images": {lab: f"spectrum_{lab}.png" for lab in labels},
                "spectrum_layout": "log(1+|F|)/max per channel; DC at (x, y) = (W//2, H//2); "
                                   "frequency (kx, ky) at (W//2 + kx, H//2 + ky)",
                "amplitude": "real-cosine amplitude a_k = 2|F_k|/(W H) (|F_k|/(W H) when self-conjugate), "
                             "mean over the distinct frequencies of each bin",
                "strongest": peaks,
                "radial_profile": prof.to_dict(labels),
            }
            path = out / "radial_profile.json"
            atomic_write(path, json.dumps(doc, indent=1) + "\n")
            written.append(path)
            path = out / "radial_profile.png"
            profile_plot(prof, labels, img.alpha_channel, show_path(Path(image).name), path)
            written.append(path)
    except OSError as e:
        fail(f"{e.filename or out}: cannot write output ({e.strerror or e})", 1)
    except FourtexError as e:
        fail(f"cannot write output: {e}", 1)
    if quiet:
        return
    if sys.stdout.isatty():  # the details for a person at a terminal; the summary line in every run
        top = ", ".join(f"({p['kx']}, {p['ky']}) {p['amplitude']:.4g}" for p in peaks[:4])
        click.echo(f"{image}: {w}x{h}, {nch} channel(s); strongest non-DC frequencies: {top or 'none'}")
        click.echo("wrote " + ", ".join(str(p) for p in written))
    click.echo(f"spectrum: {w}x{h}, {nch} channel(s), {len(written)} files in {time.perf_counter() - start:.2f} s "
               f"-> {show_path(out)}", err=True)


