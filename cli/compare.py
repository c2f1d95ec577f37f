"""``fourtex compare``: every filter against the ground truth on one scene (docs/design.md §9)."""

from __future__ import annotations

from pathlib import Path

import click

from fourtex.analysis.report import text_table
from fourtex.analysis.rows import RowContext, choose_rows
from fourtex.analysis.suites import suite_for
from fourtex.cli.common import check_output_dir, check_scene_file, fail, handle_errors, parse_size, usage_errors
from fourtex.core.errors import FourtexError, show_path
from fourtex.io.atomic import atomic_group
from fourtex.preview.scene import load_scene

#: --quick renders at most this many pixels on the long side (keeping the aspect ratio).
QUICK_SIZE = 128
#: Most timed runs and flicker frames (each is one more render of every row).
MAX_RUNS = 100
MAX_FRAMES = 64


@click.command("compare")
@click.argument("scene", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Output folder (created if needed).")
@click.option("--runs", type=click.IntRange(min=1, max=MAX_RUNS), default=None,
              help="Timed runs per row; seconds = their median.  [default: 3; --quick: 1]")
@click.option("--frames", type=click.IntRange(min=1, max=MAX_FRAMES), default=None,
              help="Frames of the sub-pixel pan measuring flicker.  [default: 4; --quick: 2]")
@click.option("--size", callback=parse_size, metavar="WxH", help="Override the scene's image size.")
@click.option("--quick", is_flag=True,
              help=f"Reduced rows (trilinear, EWA, fourier at 3 n, OIIO peers), 1 run, 2 frames, "
                   f"at most {QUICK_SIZE} pixels on the long side unless --size is given.")
@click.option("--rows", "row_patterns", metavar="PATTERNS",
              help="Only these rows (and the truths): comma-separated globs over row labels and filter "
                   "names, chosen from the suite's whole table even with --quick, e.g. 'ewa,fourier n=*'.")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar and no output but errors.")
@handle_errors
def compare(scene, out_dir, runs, frames, size, quick, row_patterns, quiet):
    """Compare trilinear, EWA, Fourier sweeps and OpenImageIO against the reference on SCENE.

    Writes report.html (one page with everything below), results.json, results.md,
    contact_sheet.png, error_NN_*.png heat maps, frame_NN_*.png frames and pareto.png
    into the output folder. Only the filtering over the scene's lookups is timed (the
    same pixels for every row). Scenes with a normal map compare the bump methods,
    scenes with a lens the depth-of-field methods.

    Example: fourtex compare samples/scenes/slope.toml -o out/slope --size 256x256

    Exit status: 0 ok, 2 bad scene or arguments (an unknown --rows pattern), 1 any other
    failure, 130 interrupted (SIGINT, SIGTERM; no output written).
    """
    check_output_dir(out_dir)
    runs = runs if runs is not None else (1 if quick else 3)
    frames = frames if frames is not None else (2 if quick else 4)
    check_scene_file(scene)
    try:
        with usage_errors():
            sc = load_scene(scene, size=size)
    except OSError as e:
        fail(f"{show_path(scene)}: {e.strerror or e}", 2)
    if quick and size is None:
        w, h = sc.size
        if max(w, h) > QUICK_SIZE:
            f = QUICK_SIZE / max(w, h)
            sc = sc.with_size((max(1, round(w * f)), max(1, round(h * f))))

    with usage_errors():  # a bad scene value found while rendering, or an unknown --rows pattern: exit 2
        suite = suite_for(sc)
        rows = None
        if row_patterns is not None:
            rows = choose_rows(suite.rows, RowContext.for_scene(sc), row_patterns.split(","))
        result = suite.run(sc, runs=runs, frames=frames, quick=quick, rows=rows, progress=False if quiet else None)
    try:
        with atomic_group():  # every output, or none
            written = suite.write(result, out_dir, scene_name=show_path(scene.name), runs=runs, frames=frames)
    except FourtexError as e:
        fail(f"cannot write {show_path(out_dir)}: {e}")
    except OSError as e:
        fail(f"cannot write {show_path(e.filename or out_dir)}: {e.strerror or e}")
    if quiet:
        return
    for line in text_table(result.rows):
        click.echo(line)
    for message in getattr(result, "messages", []):
        click.echo(f"note: {message}")
    click.echo(f"wrote {len(written)} files to {show_path(out_dir)}; open {show_path(Path(out_dir) / 'report.html')}")
