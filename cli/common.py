"""Shared bits of the click commands: error handling and output conventions."""

from __future__ import annotations

import functools
import os
import re
import sys
import tempfile
from pathlib import Path

import click

from fourtex.core.errors import FourtexError
from fourtex.core.limits import MAX_PIXELS_ENV, MAX_SIDE, max_render_pixels
from fourtex.core.params import MAX_STORED_ENTRIES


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
        if not 1 <= n <= MAX_STORED_ENTRIES:
            self.fail(f"must be in 1..{MAX_STORED_ENTRIES}, got {n}", param, ctx)
        return n


class ByteSize(click.ParamType):
    """A number of bytes: an integer, optionally with K, M, G or T (powers of 1024, an optional ``iB``/``B``)."""

    name = "BYTES"
    _UNITS = {"": 1, "k": 2**10, "m": 2**20, "g": 2**30, "t": 2**40}

    def convert(self, value, param, ctx):
        if isinstance(value, int) and not isinstance(value, bool):
            n = value
        else:
            m = re.fullmatch(r"\s*(\d{1,20})\s*([kKmMgGtT]?)(?:i?[bB])?\s*", str(value))
            if not m:
                self.fail(f"expected a number of bytes such as 500000000, 512M or 2G, got {value!r}", param, ctx)
            n = int(m.group(1)) * self._UNITS[m.group(2).lower()]
        if n < 1:
            self.fail(f"must be at least 1 byte, got {value!r}", param, ctx)
        return n


def parse_size(ctx, param, value):
    """click callback: ``WxH`` → ``(W, H)`` (both >= 1), or None."""
    if value is None:
        return None
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", value)
    if not m:
        raise click.BadParameter(f"expected WxH, e.g. 256x256, got {value!r}")
    if len(m.group(1)) > 9 or len(m.group(2)) > 9:
        raise click.BadParameter(f"must be at most {MAX_SIDE} pixels a side, got {value!r}")
    w, h = int(m.group(1)), int(m.group(2))
    if w < 1 or h < 1:
        raise click.BadParameter(f"must be at least 1x1, got {w}x{h}")
    if w > MAX_SIDE or h > MAX_SIDE or w * h > max_render_pixels():
        raise click.BadParameter(f"{w}x{h} is too large: at most {MAX_SIDE} a side and {max_render_pixels():,} "
                                 f"pixels (what this machine's memory holds at ~1 KiB a pixel)")
    return w, h


class Bounded(click.ParamType):
    """A number checked by ``check(value)`` (a bound from :mod:`fourtex.core.params`); usage error otherwise."""

    def __init__(self, check, kind=float, name: str = "number"):
        self.check, self.kind, self.name = check, kind, name

    def convert(self, value, param, ctx):
        if isinstance(value, str):
            try:
                value = self.kind(value.strip())
            except ValueError:
                self.fail(f"{value!r} is not {'an integer' if self.kind is int else 'a number'}", param, ctx)
        try:
            return self.check(value)
        except ValueError as e:
            self.fail(str(e), param, ctx)


class ParamField(Bounded):
    """A number validated by one field of a parameter dataclass (``PreprocessParams.check``).

    The bound lives with the parameter (:mod:`fourtex.core.params`); the CLI turns its
    ValueError into a usage error (exit 2) before any work. NaN and infinities are refused.
    """

    def __init__(self, params_cls, field: str, kind=float, metavar: str | None = None):
        super().__init__(functools.partial(params_cls.check, field), kind,
                         metavar or ("integer" if kind is int else "number"))
        self.params_cls, self.field = params_cls, field


def int_range(low: int, high: int, name: str):
    """A checker for :class:`Bounded`: an integer in ``low..high``."""
    def check(v):
        if isinstance(v, bool) or not isinstance(v, int) or not low <= v <= high:
            raise ValueError(f"{name} must be an integer in {low}..{high}, got {v!r}")
        return v

    return check


def _nearest_existing(path: Path) -> Path:
    p = path.absolute()
    while not os.path.lexists(p) and p != p.parent:
        p = p.parent
    return p


def _probe_writable(folder: Path) -> str | None:
    """None if a file can be created in ``folder`` (really tried: permission bits lie to root), else why not."""
    try:
        fd, name = tempfile.mkstemp(prefix=".fourtex-probe.", dir=folder)
    except OSError as e:
        return e.strerror or str(e)
    os.close(fd)
    os.unlink(name)
    return None


def _check_writable(path: Path, folder: Path, option: str) -> None:
    """click.BadParameter naming ``path`` unless ``folder``, or its nearest existing ancestor when it is
    missing, is a folder in which a file can be created."""
    base = _nearest_existing(folder)
    if not base.is_dir():
        raise click.BadParameter(f"{path}: {base} is not a folder", param_hint=option)
    why = _probe_writable(base)
    if why:
        raise click.BadParameter(f"{path}: cannot write in {base} ({why})", param_hint=option)


def check_output_dir(path, option: str = "'-o' / '--output'") -> Path:
    """Up-front check of an output folder: a folder (or creatable) where files can be written.

    Raises click.BadParameter (exit 2) for ``-o /dev/null``, a file in the way, a missing
    parent that cannot be created, or a read-only folder -- before any work is done.
    """
    path = Path(path)
    if os.path.lexists(path) and not path.is_dir():
        raise click.BadParameter(f"{path} exists and is not a folder", param_hint=option)
    _check_writable(path, path, option)
    return path


def check_output_file(path, option: str = "'-o' / '--output'") -> Path:
    """Up-front check of an output file: absent or a regular file, in a folder where files can be written.

    Raises click.BadParameter (exit 2) for a folder or a device (``/dev/null``) at
    ``path`` and for a read-only or missing-and-uncreatable folder.
    """
    path = Path(path)
    if os.path.lexists(path) and not path.is_file():
        raise click.BadParameter(f"{path} exists and is not a regular file", param_hint=option)
    _check_writable(path, path.parent, option)
    return path


def set_max_pixels(value: int | None) -> None:
    """Apply ``--max-pixels`` to this process and to the worker processes it starts."""
    if value is not None:
        os.environ[MAX_PIXELS_ENV] = str(value)


#: The ``--max-pixels`` option of commands that read images.
max_pixels_option = click.option(
    "--max-pixels", type=click.IntRange(1), default=None, metavar="N",
    help="Refuse images of more pixels, checked from the header before decoding "
         "[default: what this machine's memory holds, about memory / 256 B; or $FOURTEX_MAX_PIXELS].")


#: Image files fourtex writes, by extension (``fourtex.io.images.write_image`` decides the encoding).
IMAGE_OUTPUT_EXTENSIONS = (".png", ".exr", ".tif", ".tiff")


def check_extension(path, allowed, option: str) -> None:
    """Usage error (exit 2) unless ``path`` ends in one of ``allowed``: checked before any work."""
    if Path(path).suffix.lower() not in allowed:
        raise click.BadParameter(f"{path}: unsupported extension {Path(path).suffix or '(none)'!r} "
                                 f"(use {', '.join(allowed)})", param_hint=option)


def check_report_path(path) -> None:
    """A ``--report`` path must be ``*.json``, a file (not a folder), and writable: checked before any work."""
    check_extension(path, (".json",), "'--report'")
    check_output_file(path, "'--report'")
