"""Shared bits of the click commands: error handling and output conventions."""

from __future__ import annotations

import functools
import sys

import click

from fourtex.errors import FourtexError


def fail(message: str, code: int = 1):
    """Print ``error: message`` to stderr and exit with ``code``."""
    click.echo(f"error: {message}", err=True)
    sys.exit(code)


def handle_errors(fn):
    """Turn FourtexError into ``error: ...`` + exit 1 (bad input), ValueError into exit 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except FourtexError as e:
            fail(str(e), 1)
        except ValueError as e:
            fail(str(e), 2)

    return wrapper


def interactive() -> bool:
    """A progress bar is shown only on a terminal."""
    return sys.stderr.isatty()


class FrequenciesType(click.ParamType):
    """An integer >= 1 or the word ``all``."""

    name = "N|all"

    def convert(self, value, param, ctx):
        if isinstance(value, int) or value is None:
            return value
        if str(value).lower() == "all":
            return "all"
        try:
            n = int(value)
        except ValueError:
            self.fail(f"{value!r} is neither an integer nor 'all'", param, ctx)
        if n < 1:
            self.fail(f"must be >= 1, got {n}", param, ctx)
        return n
