"""Shared bits of the click commands: error handling and output conventions."""

from __future__ import annotations

import functools
import re
import sys

import click

from fourtex.core.errors import FourtexError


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


def parse_size(ctx, param, value):
    """click callback: ``WxH`` → ``(W, H)`` (both >= 1), or None."""
    if value is None:
        return None
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", value)
    if not m:
        raise click.BadParameter(f"expected WxH, e.g. 256x256, got {value!r}")
    w, h = int(m.group(1)), int(m.group(2))
    if w < 1 or h < 1:
        raise click.BadParameter(f"must be at least 1x1, got {w}x{h}")
    return w, h
