"""``fourtex shader``: write the GLSL shaders (Fourier and trilinear filtering of a bundle) for an engine."""

from __future__ import annotations

from pathlib import Path

import click

from fourtex.cli.common import check_output_dir, fail, handle_errors
from fourtex.gpu.source import LIBRARY_FILES, layout_version, write_shaders


@click.command("shader")
@click.option("-o", "--output", "out_dir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Folder to write the shader files into (created if needed).")
@handle_errors
def shader(out_dir):
    """Write fourtex's GLSL shaders into a folder.

    fourtex_fourier.glsl and fourtex_trilinear.glsl are libraries to include after a
    "#version 450 core" or "#version 300 es" line; their header comments document the
    uniform block and the textures (see docs/gpu.md for uploading a bundle to OpenGL
    or Vulkan). fullscreen.vert, deferred_fourier.frag and deferred_box.frag are
    fourtex's own deferred-texturing pass, an example of their use.

    Example: fourtex shader -o shaders/

    Exit status: 0 ok, 2 the folder cannot be written (checked before writing, as every
    command does), 1 a write that failed (disk full), 130 interrupted (SIGINT, SIGTERM;
    no shader half-written).
    """
    check_output_dir(out_dir)
    try:
        written = write_shaders(out_dir)
    except OSError as e:
        fail(f"{out_dir}: {e.strerror or e}", 1)
    for p in written:
        click.echo(f"{p}{'  (library)' if p.name in LIBRARY_FILES else ''}")
    click.echo(f"bundle layout version {layout_version()}")
