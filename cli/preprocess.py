"""``fourtex preprocess``: textures → bundles, in batch."""

from __future__ import annotations

import sys

import click
from tqdm import tqdm

from fourtex.batch.discover import discover
from fourtex.batch.jobs import run_batch
from fourtex.batch.report import write_report
from fourtex.cli.common import (
    FrequenciesType,
    ParamField,
    check_output_dir,
    check_output_file,
    fail,
    interactive,
    max_pixels_option,
    set_max_pixels,
)
from fourtex.core.constants import COLORSPACES
from fourtex.core.errors import FourtexError
from fourtex.core.params import DEFAULTS, MAX_ANGLES, SIGMA_RANGE, PreprocessParams, SBMParams
from fourtex.formats.bundle import COMPRESSIONS, DEFAULT_COMPRESSION


@click.command("preprocess")
@click.argument("paths", nargs=-1, required=True, type=click.Path())
@click.option("-o", "--output", "out", required=True, type=click.Path(file_okay=False),
              help="Output folder; bundles go to OUT/<relative path>/<stem>.ftex.")
@click.option("--dft", type=click.Choice(PreprocessParams.CHOICES["dft"]), default=DEFAULTS.dft, show_default=True,
              help="Spectrum method: scipy FFT, or the exact matrix DFT (slow; for verification).")
@click.option("--harshness", type=ParamField(PreprocessParams, "harshness"), default=DEFAULTS.harshness,
              show_default=True, help="Band of level L: |k| < c * size_L / 2.")
@click.option("--fourier-from-level", "fourier_from_level", type=ParamField(PreprocessParams, "fourier_from_level", int),
              show_default=True,
              default=DEFAULTS.fourier_from_level,
              help="Hybrid level K: levels below keep their full band and get no frequency sets.")
@click.option("--angles", type=ParamField(PreprocessParams, "angles", int), default=DEFAULTS.angles, show_default=True,
              help=f"Footprint angle sectors over [0, 180) degrees (1..{MAX_ANGLES}).")
@click.option("--frequencies", type=FrequenciesType(), default=str(DEFAULTS.frequencies), show_default=True,
              help="Frequencies kept per bin, or 'all' (every candidate; for verification).")
@click.option("--rank", type=click.Choice(PreprocessParams.CHOICES["rank"]), default=DEFAULTS.rank,
              show_default=True, help="Ranking of candidates: amplitude x footprint attenuation, or amplitude.")
@click.option("--sigma", type=ParamField(PreprocessParams, "sigma"), default=DEFAULTS.sigma, show_default=True,
              help=f"Gaussian pixel filter, in pixels (for footprint ranking; {SIGMA_RANGE[0]:g}..{SIGMA_RANGE[1]:g}).")
@click.option("--colorspace", type=click.Choice(COLORSPACES), default="auto", show_default=True,
              help="auto: 8/16-bit files are sRGB, float files linear.")
@click.option("--normal-maps", "normal_globs", multiple=True, metavar="GLOB",
              help="Treat matching files as normal maps (also *_normal.*, *_nrm.*, *_n.*): "
                   "no colour decoding, plus an SBM file in the bundle.")
@click.option("--vectors", default="auto", show_default=True,
              help="SBM exemplars per texel for normal maps: 'auto' (level + 1) or an integer.")
@click.option("--compression", type=click.Choice(COMPRESSIONS), default=DEFAULT_COMPRESSION,
              show_default=True, help="EXR compression of the bundle images (none: fastest, zip: smallest).")
@click.option("-j", "--jobs", type=click.IntRange(1), default=None, help="Worker processes [default: all cores].")
@click.option("--force", is_flag=True, help="Redo textures whose bundle is up to date.")
@click.option("-q", "--quiet", is_flag=True,
              help="No progress bar and no summary (both are shown only on a terminal anyway).")
@click.option("--report", "report", type=click.Path(dir_okay=False), default=None,
              help="Write a JSON report, one row per texture.")
@max_pixels_option
def preprocess(paths, out, dft, harshness, fourier_from_level, angles, frequencies, rank, sigma, colorspace,
               normal_globs, vectors, compression, jobs, force, quiet, report, max_pixels):
    """Pre-process textures (files or folders) into bundles.

    Each texture becomes OUT/<relative path>/<stem>.ftex/ with manifest.json,
    mip.exr (harsh MIP pyramid, TextureSystem-ready) and freqsets.exr.
    Exit status: 0 all done, 1 some texture failed (the others are written),
    2 usage error.

    \b
    Example:
      fourtex preprocess samples/textures -o out --jobs 2 --report out/report.json
    """
    check_output_dir(out)
    if report:
        check_output_file(report, "'--report'")
    set_max_pixels(max_pixels)
    sbm_checked = _sbm_params(vectors)
    try:
        tasks = discover(paths, out, normal_globs=normal_globs)
    except FourtexError as e:
        fail(str(e), 2)
    if not tasks:
        fail("no images found in " + ", ".join(paths), 2)
    params = PreprocessParams(dft=dft, harshness=harshness, fourier_from_level=fourier_from_level,
                              angles=angles, frequencies=frequencies, rank=rank, sigma=sigma)
    sbm_params = sbm_checked if any(t.normal_map for t in tasks) else None
    bar = tqdm(total=len(tasks), unit="tex", disable=quiet or not interactive(), dynamic_ncols=True)

    def progress(row):
        bar.update(1)
        if row["status"] == "failed":
            bar.write(f"error: {row['error'].splitlines()[0]}", file=sys.stderr)

    try:
        rows = run_batch(tasks, params, jobs=jobs, colorspace=colorspace, force=force, progress=progress,
                         sbm_params=sbm_params, compression=compression)
    finally:
        bar.close()
    if report:
        write_report(report, rows, params=params.to_dict())
    failed = [r for r in rows if r["status"] == "failed"]
    if not quiet and interactive():  # like maketx: nothing but errors when piped
        ok = sum(r["status"] == "ok" for r in rows)
        skipped = sum(r["status"] == "skipped" for r in rows)
        click.echo(f"{ok} written, {skipped} up to date, {len(failed)} failed -> {out}", err=True)
    sys.exit(1 if failed else 0)


def _sbm_params(vectors: str) -> dict:
    if vectors == "auto":
        return {"vectors": "auto"}
    try:
        k = int(vectors)
    except ValueError:
        raise click.BadParameter(f"{vectors!r} is neither 'auto' nor an integer", param_hint="--vectors")
    try:
        return {"vectors": SBMParams.check("vectors", k)}
    except ValueError as e:
        raise click.BadParameter(str(e), param_hint="--vectors") from None
