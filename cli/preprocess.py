"""``fourtex preprocess``: textures → bundles, in batch (the engine is :mod:`fourtex.batch.engine`)."""

from __future__ import annotations

import functools

import click

from fourtex.batch.incremental import bundle_identity, plan_bundle
from fourtex.batch.job import Job
from fourtex.cli.batching import batch_options, run_command
from fourtex.cli.common import (
    ByteSize,
    FrequenciesType,
    ParamField,
    check_output_dir,
    max_pixels_option,
    set_max_pixels,
)
from fourtex.cli.spline_options import spline_options
from fourtex.core.constants import (
    BUNDLE_COMPRESSIONS,
    BUNDLE_STORAGES,
    COLORSPACES,
    DEFAULT_BUNDLE_COMPRESSION,
    DEFAULT_BUNDLE_STORAGE,
)
from fourtex.core.params import DEFAULTS, MAX_ANGLES, SIGMA_RANGE, PreprocessParams, SBMParams


# long: click passes one keyword per command-line option; the body only builds the params and runs.
@click.command("preprocess")
@click.argument("paths", nargs=-1, required=True, type=click.Path())
@click.option("-o", "--output", "out", required=True, type=click.Path(file_okay=False),
              help="Output folder; bundles go to OUT/<relative path>/<stem>.ftex.")
@click.option("--dft", type=click.Choice(PreprocessParams.CHOICES["dft"]), default=DEFAULTS.dft, show_default=True,
              help="Spectrum method: scipy FFT, or the exact matrix DFT (slow; for verification).")
@click.option("--harshness", type=ParamField(PreprocessParams, "harshness"), default=DEFAULTS.harshness,
              show_default=True, help="Band of level L: |k| < c * size_L / 2.")
@click.option("--fourier-from-level", "fourier_from_level",
              type=ParamField(PreprocessParams, "fourier_from_level", int),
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
                   "no colour decoding, plus an SBM file in the bundle. Matched ignoring case: a GLOB "
                   "with a / against the path relative to the input folder, one without against the "
                   "file name (docs/batch.md).")
@click.option("--vectors", default="auto", show_default=True,
              help="SBM exemplars per texel for normal maps: 'auto' (level + 1) or an integer.")
@click.option("--compression", type=click.Choice(BUNDLE_COMPRESSIONS), default=DEFAULT_BUNDLE_COMPRESSION,
              show_default=True, help="EXR compression of the bundle images (auto: per part; none: fastest, "
                                      "zip: smallest of the lossless ones).")
@click.option("--storage", type=click.Choice(BUNDLE_STORAGES), default=DEFAULT_BUNDLE_STORAGE, show_default=True,
              help="Numbers as half-float or float32: auto keeps the bundle exact for its source (an 8-bit "
                   "source's reconstruction rounds back to its codes) with the least precision (an sRGB one: "
                   "half mip.exr plus mip_residual.exr); half everywhere; float as before.")
@click.option("--max-bundle-bytes", type=ByteSize(), default=None, metavar="BYTES",
              help="Refuse (error, nothing written) a texture whose bundle would exceed this size uncompressed "
                   "(e.g. 512M; --frequencies all on large textures). Bundles above 16x their source's float32 "
                   "texels always get a warning with the projected size.")
@max_pixels_option
@spline_options
@batch_options
def preprocess(paths, out, dft, harshness, fourier_from_level, angles, frequencies, rank, sigma, colorspace,
               normal_globs, vectors, compression, storage, max_bundle_bytes, max_pixels, jobs, force, keep_extension,
               executor, scheduler, connect_timeout, shard, quiet, prune, report, spline):
    """Pre-process textures (files or folders, searched recursively) into bundles.

    Each texture becomes OUT/<relative path>/<stem>.ftex/ with manifest.json,
    mip.exr (harsh MIP pyramid, TextureSystem-ready; with mip_residual.exr, its extra
    bits, for 8-bit sRGB sources) and freqsets.exr; the manifest
    records every file's size and SHA-256. A texture whose bundle is up to date (same
    source, parameters and fourtex version, files intact) is skipped; a damaged one is
    rebuilt. Two inputs that map to one bundle are a usage error (see --keep-extension).

    Exit status: 0 all done, 1 some texture failed (the others are written),
    2 usage error (nothing done), 130 interrupted (after the textures in progress).

    \b
    Examples:
      fourtex preprocess samples/textures -o out --jobs 2 --report out/report.json
      fourtex preprocess lib -o out --shard 2/4
      fourtex preprocess lib -o /shared/out --executor dask --scheduler tcp://10.0.0.5:8786
    """
    check_output_dir(out)
    set_max_pixels(max_pixels)
    params = PreprocessParams(dft=dft, harshness=harshness, fourier_from_level=fourier_from_level,
                              angles=angles, frequencies=frequencies, rank=rank, sigma=sigma, **spline)
    sbm = _sbm_params(vectors)
    job = Job("preprocess", {"params": params.to_dict(), "colorspace": colorspace, "sbm": sbm,
                             "compression": compression, "storage": storage, "max_bundle_bytes": max_bundle_bytes})
    identity = functools.partial(bundle_identity, params, colorspace=colorspace, sbm=sbm, compression=compression,
                                 storage=storage)

    def plan(task, *, force):
        return plan_bundle(task, identity(normal_map=task.normal_map), force=force)

    report_params = {**params.to_dict(), "colorspace": colorspace, "compression": compression, "storage": storage,
                     "vectors": sbm["vectors"], "normal_maps": list(normal_globs), "keep_extension": keep_extension}
    run_command("preprocess", paths, out, suffix=".ftex", job=job, plan=plan, params=report_params,
                normal_globs=normal_globs, keep_extension=keep_extension, jobs=jobs, force=force, quiet=quiet,
                report=report, executor=executor, scheduler=scheduler, shard_spec=shard, prune=prune,
                connect_timeout=connect_timeout, prepare=_preload_fft)


def _preload_fft(count: int) -> None:
    """Many textures on this process's threads: scipy.fft's faster transforms pay for its import
    (loaded on a thread meanwhile); a few do without it (fourtex.preprocess.spectrum, issue 21)."""
    import importlib  # deferred: the stack loads where the textures run (a worker, for other executors)

    spectrum = importlib.import_module("fourtex.preprocess.spectrum")
    if count >= spectrum.FFT_PRELOAD_TEXTURES:
        spectrum.preload_scipy_fft()


def _sbm_params(vectors: str) -> dict:
    if str(vectors).strip().lower() == "auto":
        return {"vectors": "auto"}
    try:
        k = int(vectors)
    except ValueError:
        raise click.BadParameter(f"{vectors!r} is neither 'auto' nor an integer", param_hint="--vectors") from None
    try:
        return {"vectors": SBMParams.check("vectors", k)}
    except ValueError as e:
        raise click.BadParameter(str(e), param_hint="--vectors") from None
