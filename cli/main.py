"""The ``fourtex`` command group.

Each subcommand lives in its own module and is listed once in :data:`COMMANDS`. The
group imports a command's module only when that command runs (or when ``--help``
lists them all), so ``fourtex preprocess`` -- and every batch worker process, which
re-imports this module when it starts -- loads only what pre-processing needs.
"""

from __future__ import annotations

import importlib

import click

from fourtex import __version__
from fourtex.cli.common import guarded, handle_errors

#: command name -> (module under fourtex.cli, attribute).
COMMANDS = {
    "preprocess": ("preprocess", "preprocess"),
    "reconstruct": ("bundles", "reconstruct"),
    "inspect": ("bundles", "inspect"),
    "approximate": ("approximate", "approximate"),
    "spectrum": ("spectrum", "spectrum"),
    "render-preview": ("render", "render_preview"),
    "compare": ("compare", "compare"),
    "sbm": ("sbm", "sbm"),
    "shader": ("shader", "shader"),
    "verify": ("verify", "verify"),
}


class LazyGroup(click.Group):
    """A click group whose subcommands are imported on first use."""

    def list_commands(self, ctx):
        return sorted(COMMANDS)

    def get_command(self, ctx, name):
        if name not in COMMANDS:
            return None
        module, attr = COMMANDS[name]
        cmd = getattr(importlib.import_module(f"fourtex.cli.{module}"), attr)
        cmd.callback = handle_errors(cmd.callback)  # every command in the one error style (cli/common.py)
        return cmd

    def invoke(self, ctx):
        # From before a command's module is imported: SIGTERM exits 130, errors print in one style.
        with guarded("fourtex"):
            return super().invoke(ctx)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="fourtex")
def main():
    """fourtex: Fourier texture pre-processing, filtering previews and Super Bump Mapping.

    Run `fourtex COMMAND --help` for each command's options and an example.
    """
