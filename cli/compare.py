"""``fourtex compare``: every filter against the ground truth on one scene (docs/design.md §9)."""

from __future__ import annotations

from pathlib import Path

import click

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
@handle_errors
def compare(scene, out_dir, runs, frames, size, quick):
    """Compare trilinear, EWA, Fourier sweeps and OpenImageIO against the reference on SCENE.

    Writes results.json, results.md, contact_sheet.png, error_NN_*.png heat maps and
    pareto.png into the output folder. Only the filtering over the scene's lookups is
    timed (the same pixels for every row).

    Example: fourtex compare samples/scenes/slope.toml -o out/slope --size 256x256

    Exit status: 0 ok, 2 bad scene or arguments, 1 any other failure, 130 interrupted
    (SIGINT, SIGTERM; no output written).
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

    with usage_errors():  # a bad scene value found while rendering: exit 2
        suite = suite_for(sc)
        result = suite.run(sc, runs=runs, frames=frames, quick=quick)
    try:
        with atomic_group():  # every output, or none
            written = suite.write(result, out_dir, scene_name=show_path(scene.name), runs=runs, frames=frames)
    except FourtexError as e:
        fail(f"cannot write {show_path(out_dir)}: {e}")
    except OSError as e:
        fail(f"cannot write {show_path(e.filename or out_dir)}: {e.strerror or e}")
    truths = list(getattr(result.rows[0], "truths", {}) or {})[1:]
    click.echo(f"{'row':<28s} {'seconds':>9s} {'RMSE':>9s} {'PSNR':>7s} {'flicker':>9s}"
               + "".join(f" {'RMSE ' + t[:9]:>15s}" for t in truths))
    for r in result.rows:
        ps = "inf" if r.psnr == float("inf") else f"{r.psnr:.2f}"
        click.echo(f"{r.label:<28s} {r.seconds:9.4f} {r.rmse:9.5f} {ps:>7s} {r.flicker:9.5f}"
                   + "".join(f" {r.metric('rmse', t):15.5f}" for t in truths))
    for r in result.rows:
        extra = getattr(r, "extra", {}) or {}
        if "noise_floor" in extra:
            click.echo(f"noise floor ({extra['truth']}): {extra['noise_floor']:.3g} RMS, "
                       f"{extra.get('unconverged', 0)} unconverged pixel(s)")
    click.echo(f"wrote {len(written)} files to {show_path(out_dir)}")
