"""``fourtex sbm``: Super Bump Mapping pre-processing of normal and height maps."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import click
import numba
from tqdm import tqdm

from fourtex import __version__
from fourtex.batch.jobs import sbm_job
from fourtex.bump.normals import INPUT_KINDS
from fourtex.core.constants import IMAGE_EXTENSIONS
from fourtex.cli.common import Bounded, ParamField, check_output_dir, check_output_file, max_pixels_option, set_max_pixels
from fourtex.core.params import DEFAULT_MAX_CYCLES, DEFAULT_MAX_SAMPLES, MAX_VECTORS, SBMParams, check_height_scale
from fourtex.io.atomic import atomic_write


class _Vectors(click.ParamType):
    """``auto`` or an integer number of exemplars per texel."""

    name = "auto|k"

    def convert(self, value, param, ctx):

        if isinstance(value, int) and not isinstance(value, bool):
            k = value
        elif str(value).strip().lower() == "auto":
            return "auto"
        else:
            try:
                k = int(str(value).strip())
            except ValueError:
                self.fail(f"{value!r} is neither 'auto' nor an integer", param, ctx)
        if not 1 <= k <= MAX_VECTORS:
            self.fail(f"{k} is not in 1..{MAX_VECTORS}", param, ctx)
        return k


def _expand(inputs) -> list[tuple[str, str | None]]:
    """Input arguments to ``(file, problem)`` pairs; folders give their image files (not recursive)."""
    out = []
    for raw in inputs:
        p = Path(raw)
        if p.is_dir():
            files = sorted(f for f in p.iterdir()
                           if f.is_file() and not f.name.startswith(".") and f.suffix.lower() in IMAGE_EXTENSIONS)
            if not files:
                out.append((str(p), "folder holds no image files"))
            out.extend((str(f), None) for f in files)
        elif p.exists():
            out.append((str(p), None))
        else:
            out.append((str(p), "no such file or folder"))
    return out


@click.command("sbm")
@click.argument("inputs", nargs=-1, required=True, metavar="NORMALMAP...")
@click.option("-o", "--output", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Folder for OUT/<stem>.sbm (created if missing).")
@click.option("--vectors", type=_Vectors(), default="auto", show_default=True,
              help="Exemplars per texel: 'auto' = level + 1 (thesis table 29), or a fixed k.")
@click.option("--text", is_flag=True, help="Also write the plain-text export OUT/<stem>.sbm.txt.")
@click.option("--input", "input_kind", type=click.Choice(INPUT_KINDS), default="auto", show_default=True,
              help="How to read the images: auto = 1 channel is height, 3-4 channels normals.")
@click.option("--height-scale", type=Bounded(check_height_scale), default=1.0, show_default=True,
              help="Height maps: level-0 texels of displacement per unit height.")
@click.option("--max-cycles", type=ParamField(SBMParams, "max_cycles", int), default=None,
              help="Learning-cycle cap per texel [default: 100].")
@click.option("--max-samples", type=ParamField(SBMParams, "max_samples", int), default=None,
              help="Learning-set cap per block; larger blocks learn on a seeded sample "
                   "(all vectors are grouped) [default: 1024].")
@click.option("--seed", type=click.IntRange(min=0, max=2**64 - 1), default=0, show_default=True,
              help="Seed of the per-texel generators.")
@click.option("--jobs", type=click.IntRange(min=1), default=None,
              help="Worker threads for the learning kernel [default: all cores]; the output does not depend on it.")
@click.option("--quiet", is_flag=True, help="No progress or per-file messages.")
@click.option("--report", type=click.Path(dir_okay=False), default=None,
              help="Write a JSON report (one row per file) here.")
@click.option("--force", is_flag=True, help="Overwrite existing .sbm files (otherwise they are skipped).")
@max_pixels_option
def sbm(inputs, out_dir, vectors, text, input_kind, height_scale, max_cycles, max_samples, seed, jobs,
        quiet, report, force, max_pixels):
    """Pre-process normal maps (or height maps) into Super Bump Mapping pyramids.

    Each NORMALMAP (file or folder of images) gives OUT/<stem>.sbm: per MIP level, per
    texel, k exemplar groups (unit direction, weight, spread Q) learnt from the level-0
    normals under the texel. Exit status: 0 all ok, 1 some file failed (the others are
    still written), 2 usage error.

    \b
    Example:
      fourtex sbm samples/normals/grid_normal.png -o sbm_out --vectors auto --text
    """


    check_output_dir(out_dir)
    if report:
        check_output_file(report, "'--report'")
    set_max_pixels(max_pixels)

    threads_before = numba.get_num_threads()
    if jobs is not None:
        numba.set_num_threads(min(jobs, numba.config.NUMBA_NUM_THREADS))
    params = {"vectors": vectors, "seed": seed,
              "max_cycles": DEFAULT_MAX_CYCLES if max_cycles is None else max_cycles,
              "max_samples": DEFAULT_MAX_SAMPLES if max_samples is None else max_samples,
              "input": input_kind, "height_scale": height_scale, "text": text}
    out = Path(out_dir)
    items = _expand(inputs)
    rows = []
    claimed: dict[str, str] = {}
    seen: set[str] = set()
    show_bar = not quiet and sys.stderr.isatty()
    bar = None
    if show_bar:

        bar = tqdm(total=len(items), unit="file", file=sys.stderr, leave=False)
    try:
        for path, problem in items:
            key = os.path.realpath(path)
            if key in seen and problem is None:
                if bar is not None:
                    bar.update(1)
                continue  # the same file named twice
            seen.add(key)
            target = out / (Path(path).stem + ".sbm")
            if problem is None and str(target) in claimed:
                problem = f"output {target} would also be written from {claimed[str(target)]}"
            if problem is not None:
                row = {"input": path, "output": None, "status": "failed", "seconds": 0.0,
                       "error": f"{path}: {problem}"}
            elif target.exists() and not force:
                claimed[str(target)] = path
                row = {"input": path, "output": str(target), "status": "skipped", "seconds": 0.0,
                       "error": None, "reason": "output exists (use --force to overwrite)"}
            else:
                claimed[str(target)] = path
                if bar is not None:
                    bar.set_postfix_str(Path(path).name)
                try:
                    row = sbm_job(path, target, params)
                except Exception as e:  # keep going: one bad file must not stop the batch
                    row = {"input": path, "output": str(target), "status": "failed", "seconds": 0.0,
                           "error": f"{path}: internal error {type(e).__name__}: {e}"}
            rows.append(row)
            if bar is not None:
                bar.update(1)
            if not quiet:
                _echo_row(row, bar)
    finally:
        if bar is not None:
            bar.close()
        numba.set_num_threads(threads_before)
    n_failed = sum(r["status"] == "failed" for r in rows)
    summary = {"ok": sum(r["status"] == "ok" for r in rows), "failed": n_failed,
               "skipped": sum(r["status"] == "skipped" for r in rows)}
    if report:
        doc = {"command": "sbm", "fourtex_version": __version__, "params": params, "output": str(out),
               "summary": summary, "rows": rows}
        atomic_write(report, json.dumps(doc, indent=2, sort_keys=True) + "\n")
    if not quiet:
        click.echo(f"sbm: {summary['ok']} ok, {summary['failed']} failed, {summary['skipped']} skipped", err=True)
    click.get_current_context().exit(1 if n_failed else 0)


def _echo_row(row, bar):
    write = bar.write if bar is not None else (lambda s: click.echo(s, err=True))
    if row["status"] == "ok":
        msg = (f"ok {row['input']} -> {row['output']} ({row['kind']} {row['width']}x{row['height']}, "
               f"{row['levels']} levels, {row['seconds']:.2f} s)")
        if row.get("replaced_normals"):
            msg += f"; warning: {row['replaced_normals']} zero or non-finite normals replaced by (0, 0, 1)"
        write(msg)
    elif row["status"] == "skipped":
        write(f"skipped {row['input']}: {row['reason']}")
    else:
        write(f"failed {row['error']}")
