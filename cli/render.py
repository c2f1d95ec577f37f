"""``fourtex render-preview``: render a TOML scene on the CPU to PNG (sRGB) or EXR (linear)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import click

from fourtex.cli.common import (
    IMAGE_OUTPUT_EXTENSIONS,
    check_output_file,
    check_scene_file,
    fail,
    handle_errors,
    image_output_help,
    parse_size,
    usage_errors,
)
from fourtex.core.errors import FourtexError, show_path
from fourtex.core.params import MAX_STORED_ENTRIES
from fourtex.io.images import write_image
from fourtex.preview.pipeline import render
from fourtex.preview.scene import load_scene
from fourtex.sampling.filters import check_filter_name


@click.command("render-preview")
@click.argument("scene", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help=f"Output image: {image_output_help()}.")
@click.option("--filter", "filter_name", metavar="NAME", help="Use this filter for every object.")
@click.option("--frequencies", type=click.IntRange(min=0, max=MAX_STORED_ENTRIES), metavar="N",
              help="Frequencies per bin for the fourier and gl-fourier filters (passes frequencies=N).")
@click.option("--size", callback=parse_size, metavar="WxH", help="Override the scene's image size.")
@click.option("--precision", type=click.Choice(["float32", "float64"]), default="float64",
              show_default=True, help="Precision of the filter kernels.")
@click.option("--stats", "show_stats", is_flag=True, help="Print the stages run, their times and pixel counts.")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar and no summary line (errors still print).")
@handle_errors
def render_preview(scene, output, filter_name, frequencies, size, precision, show_stats, quiet):
    """Render SCENE (a TOML file) with the CPU preview renderer.

    Rays are cast analytically; each pixel's texture footprint comes from exact ray
    differentials. Pixels whose footprint is undefined (the horizon) get the
    background and are counted. A progress bar appears on a terminal for renders
    longer than a second; one summary line goes to stderr unless -q.

    \b
    Example:
      fourtex render-preview samples/scenes/slope.toml -o slope.png --size 256x256 \\
          --filter fourier --frequencies 32 --stats

    Exit status: 0 ok, 2 bad scene or arguments, 1 any other failure, 130 interrupted
    (SIGINT, SIGTERM; no output written).
    """
    if output.suffix.lower() not in IMAGE_OUTPUT_EXTENSIONS:
        raise click.BadParameter(f"unsupported extension {output.suffix!r} (use one of: "
                                 f"{', '.join(IMAGE_OUTPUT_EXTENSIONS)})", param_hint="'-o' / '--output'")
    check_output_file(output)
    if filter_name is not None:
        try:
            check_filter_name(filter_name)
        except ValueError as e:
            raise click.BadParameter(str(e), param_hint="'--filter'") from None
    options = ({f: {"frequencies": frequencies} for f in ("fourier", "gl-fourier")}
               if frequencies is not None else None)
    check_scene_file(scene)
    start = time.perf_counter()
    with usage_errors():  # a bad scene, or a bad texture it names: exit 2
        sc = load_scene(scene, size=size)
        result = render(sc, filter=filter_name, options=options, precision=precision,
                        progress=False if quiet else None)
    try:
        write_image(output, result.image)
    except FourtexError as e:
        fail(f"cannot write {show_path(output)}: {e.reason}")
    except OSError as e:
        fail(f"cannot write {show_path(output)}: {e.strerror or e}")
    if show_stats:
        click.echo(result.stats.format())
    if not quiet:
        h, w = result.image.shape[:2]
        invalid = f", {result.stats.invalid} invalid pixels painted background" if result.stats.invalid else ""
        click.echo(f"render-preview: {w}x{h} {filter_name or 'scene filters'} in "
                   f"{time.perf_counter() - start:.2f} s{invalid} -> {show_path(output)}", err=True)
    sys.stdout.flush()
