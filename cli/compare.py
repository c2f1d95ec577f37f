"""``fourtex compare``: every filter against the ground truth on one scene (docs/design.md §9)."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from fourtex.analysis.suites import suite_for
from fourtex.cli.common import check_output_dir, parse_size
from fourtex.core.errors import FourtexError
from fourtex.io.atomic import atomic_group
from fourtex.preview.scene import load_scene


def _error(message: str, code: int):
    click.echo(f"error: {message}", err=True)
    sys.exit(code)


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
def compare(scene, out_dir, runs, frames, size, quick):
    """Compare trilinear, EWA, Fourier sweeps and OpenImageIO against the reference on SCENE.

    Writes results.json, results.md, contact_sheet.png, error_NN_*.png heat maps and
    pareto.png into the output folder. Only the filtering over the scene's lookups is
    timed (the same pixels for every row).

    Example: fourtex compare samples/scenes/slope.toml -o out/slope --size 256x256

    Exit status: 0 ok, 2 bad scene or arguments, 1 any other failure.
    """
    check_output_dir(out_dir)
    runs = runs if runs is not None else (1 if quick else 3)
    frames = frames if frames is not None else (2 if quick else 4)
    try:
        sc = load_scene(scene, size=size)
    except FourtexError as e:
        _error(str(e), 2)
    except OSError as e:
        _error(f"{scene}: {e}", 2)
    if quick and size is None:
        w, h = sc.size
        if max(w, h) > QUICK_SIZE:
            f = QUICK_SIZE / max(w, h)
            sc = sc.with_size((max(1, round(w * f)), max(1, round(h * f))))

    try:
        suite = suite_for(sc)
        result = suite.run(sc, runs=runs, frames=frames, quick=quick)
    except FourtexError as e:
        _error(str(e), 2)
    except Exception as e:  # noqa: BLE001 - exit 1 with a message, not a traceback
        _error(f"compare failed: {type(e).__name__}: {e}", 1)
    try:
        with atomic_group():  # every output, or none
            written = suite.write(result, out_dir, scene_name=scene.name, runs=runs, frames=frames)
    except (OSError, FourtexError) as e:
        _error(f"cannot write {out_dir}: {e}", 1)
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
        cost = extra.get("reference_cost")
        if cost:
            click.echo(f"reference cost: {cost['cpu_seconds']:.1f} s CPU, {cost['wall_seconds']:.1f} s wall "
                       f"({cost['pixels']} pixels: {cost['scope']})")
    click.echo(f"wrote {len(written)} files to {out_dir}")
