"""The ``fourtex`` command group.

Each subcommand lives in its own module and is listed once in :data:`COMMANDS`. The
group imports a command's module only when that command runs, so ``fourtex preprocess``
-- and every batch worker process, which re-imports this module when it starts -- loads
only what pre-processing needs. ``fourtex --help`` imports none of them: it reads each
command's one-line summary from its docstring in the module's source.
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import inspect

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

    def format_commands(self, ctx, formatter):
        """The commands and their summaries, as click lists them, without importing them."""
        names = self.list_commands(ctx)
        limit = formatter.width - 6 - max(len(n) for n in names)
        # a bare Command carrying the help shortens it exactly as the real command would
        rows = [(n, click.Command(n, help=command_help(n)).get_short_help_str(limit)) for n in names]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


def command_help(name: str) -> str:
    """The help text of command ``name`` (its function's docstring, as click cleans it), from the source."""
    module, attr = COMMANDS[name]
    spec = importlib.util.find_spec(f"fourtex.cli.{module}")
    with open(spec.origin, encoding="utf-8") as f:
        tree = ast.parse(f.read(), spec.origin)
    for node in tree.body:
        if isinstance(node, ast.FunctionDef) and node.name == attr:
            return inspect.cleandoc(ast.get_docstring(node, clean=False) or "").split("\f")[0]
    return ""


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="fourtex")
def main():
    """fourtex: Fourier texture pre-processing, filtering previews and Super Bump Mapping.

    Run `fourtex COMMAND --help` for each command's options and an example.
    """
