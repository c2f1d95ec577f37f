"""``fourtex sbm``: Super Bump Mapping pre-processing of normal and height maps, in batch.

The same batch engine as ``fourtex preprocess`` (:mod:`fourtex.batch.engine`): recursive
discovery, up-front collision checks, parameter-aware skipping, the same report and
exit codes.
"""

from __future__ import annotations

import functools

import click

from fourtex.batch.incremental import plan_sbm, sbm_job_params
from fourtex.batch.job import Job
from fourtex.bump.normals import INPUT_KINDS
from fourtex.cli.batching import batch_options, run_command
from fourtex.cli.common import Bounded, ParamField, check_output_dir, handle_errors, max_pixels_option, set_max_pixels
from fourtex.core.params import (
    DEFAULT_MAX_CYCLES,
    DEFAULT_MAX_SAMPLES,
    LEARN_FROM,
    MAX_VECTORS,
    SBMParams,
    check_height_scale,
)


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


# long: click passes one keyword per command-line option; the body only builds the params and runs.
@click.command("sbm")
@click.argument("inputs", nargs=-1, required=True, metavar="NORMALMAP...")
@click.option("-o", "--output", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Output folder: OUT/<relative path>/<stem>.sbm (created if missing).")
@click.option("--vectors", type=_Vectors(), default="auto", show_default=True,
              help="Exemplars per texel: 'auto' = level + 1 (thesis table 29), or a fixed k.")
@click.option("--text", is_flag=True, help="Also write the plain-text export OUT/<stem>.sbm.txt.")
@click.option("--input", "input_kind", type=click.Choice(INPUT_KINDS), default="auto", show_default=True,
              help="How to read the images: auto = 1 channel is height, 3-4 channels normals (with a warning "
                   "for images that do not look like normal maps); normal = normal maps, no warning.")
@click.option("--height-scale", type=Bounded(check_height_scale), default=1.0, show_default=True,
              help="Height maps: level-0 texels of displacement per unit height.")
@click.option("--max-cycles", type=ParamField(SBMParams, "max_cycles", int), default=None,
              help="Learning-cycle cap per texel [default: 100].")
@click.option("--max-samples", type=ParamField(SBMParams, "max_samples", int), default=None,
              help="Learning-set cap per block; larger blocks learn on a seeded sample "
                   "(all vectors are grouped) [default: 1024].")
@click.option("--learn-from", type=click.Choice(LEARN_FROM), default="continuous", show_default=True,
              help="Learn each block from the bilinear field of its normals (sub-texel samples, what the "
                   "shade-averaging reference sees) or from the texel-centre normals only (the thesis).")
@click.option("--seed", type=click.IntRange(min=0, max=2**64 - 1), default=0, show_default=True,
              help="Seed of the per-texel generators.")
@max_pixels_option
@batch_options
@handle_errors
def sbm(inputs, out_dir, vectors, text, input_kind, height_scale, max_cycles, max_samples, learn_from, seed,
        max_pixels, jobs,
        force, keep_extension, executor, scheduler, connect_timeout, shard, quiet, prune, report):
    """Pre-process normal maps (or height maps) into Super Bump Mapping pyramids.

    Each NORMALMAP (a file, or a folder searched recursively) gives
    OUT/<relative path>/<stem>.sbm: per MIP level, per texel, k exemplar groups (unit
    direction, weight, spread Q) learnt from the level-0 normals under the texel. A file
    whose .sbm records the same source, parameters and fourtex version (and is intact)
    is skipped; changed parameters or a damaged file redo it.

    Exit status: 0 all ok, 1 some file failed (the others are still written), 2 usage
    error (nothing done), 130 interrupted (after the files in progress).

    \b
    Example:
      fourtex sbm samples/normals -o sbm_out --vectors auto --text --report sbm_out/report.json
    """
    check_output_dir(out_dir)
    set_max_pixels(max_pixels)
    params = sbm_job_params({"vectors": vectors, "seed": seed,
                             "max_cycles": DEFAULT_MAX_CYCLES if max_cycles is None else max_cycles,
                             "max_samples": DEFAULT_MAX_SAMPLES if max_samples is None else max_samples,
                             "learn_from": learn_from, "input": input_kind, "height_scale": height_scale,
                             "text": text})
    run_command("sbm", inputs, out_dir, suffix=".sbm", job=Job("sbm", {"params": params}),
                plan=functools.partial(plan_sbm, params=params), params={**params, "keep_extension": keep_extension},
                keep_extension=keep_extension, jobs=jobs, force=force, quiet=quiet, report=report,
                executor=executor, scheduler=scheduler, shard_spec=shard, prune=prune,
                connect_timeout=connect_timeout)
