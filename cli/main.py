"""The ``fourtex`` command group."""

from __future__ import annotations

import importlib

import click

from fourtex import __version__

# (module under fourtex.cli, attribute): each subcommand lives in its own file.
_COMMANDS = [
    ("preprocess", "preprocess"),
    ("bundles", "reconstruct"),
    ("bundles", "inspect"),
    ("approximate", "approximate"),
    ("spectrum", "spectrum"),
    ("render", "render_preview"),
    ("compare", "compare"),
    ("sbm", "sbm"),
]


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="fourtex")
def main():
    """fourtex: Fourier texture pre-processing, filtering previews and Super Bump Mapping.

    Run `fourtex COMMAND --help` for each command's options and an example.
    """


for _module, _attr in _COMMANDS:
    try:
        main.add_command(getattr(importlib.import_module(f"fourtex.cli.{_module}"), _attr))
    except ModuleNotFoundError as _e:  # pragma: no cover - while a command is not built yet
        if _e.name != f"fourtex.cli.{_module}":
            raise
