"""Shared bits of the click commands: the one error style and exit statuses, output conventions, option types.

Every command runs inside :func:`guarded` (the group applies it, and each command's
callback is wrapped by :func:`handle_errors`, so a command invoked on its own behaves
the same). One style for all (docs/robustness.md, "Exit status"):

- usage errors click finds while parsing options: click's own ``Error: Invalid value ...``
  and exit 2;
- everything else: one line ``error: <file or key>: <reason>`` on stderr, and exit 2
  for a usage error (a ``ValueError``, an :class:`~fourtex.core.errors.InvalidArgument`,
  or what a command marks so with :func:`usage_errors`: a bad scene), 1 for a bad input
  file or failed work (``FourtexError``, ``OSError``, ``MemoryError``, fourtex's own
  error types), 130 for SIGINT or SIGTERM -- after the atomic writers removed their
  temporaries, so nothing partial is left;
- an unexpected exception (a bug) is one line too, ``error: <command> failed: <Type>:
  <message>``, with its traceback only when ``FOURTEX_TRACEBACK=1``;
- Python warnings print as ``warning: <message>``, without source lines.
"""

from __future__ import annotations

import functools
import os
import re
import signal
import sys
import tempfile
import threading
import traceback
import warnings
from contextlib import contextmanager
from pathlib import Path

import click

from fourtex.core.errors import FourtexError, show_path
from fourtex.core.limits import MAX_PIXELS_ENV, MAX_SIDE, MAX_STORED_ENTRIES, default_max_pixels, max_render_pixels
from fourtex.io.files import open_regular

#: Exit statuses (docs/robustness.md).
EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 1, 2, 130
#: Set to 1 to print the traceback of an internal error.
TRACEBACK_ENV = "FOURTEX_TRACEBACK"


class CommandError(Exception):
    """What a command reports and exits with: ``error: <message>`` and ``status``."""

    def __init__(self, message: str, status: int = EXIT_FAILED):
        super().__init__(message)
        self.status = status


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C's KeyboardInterrupt so that every writer cleans up the same way."""


def fail(message: str, code: int = EXIT_FAILED):
    """Stop the command: print ``error: message`` to stderr and exit with ``code``."""
    raise CommandError(message, code)


@contextmanager
def usage_errors():
    """Inside the block, a FourtexError is a usage error (exit 2): a bad scene, or a bad value in it."""
    try:
        yield
    except FourtexError as e:
        raise CommandError(str(e), EXIT_USAGE) from None


def _report(e: BaseException, command: str) -> int:
    """Print what ended the command on one line; return its exit status."""
    if isinstance(e, CommandError):
        status, text = e.status, str(e)
    elif isinstance(e, BrokenPipeError):
        # The reader of stdout went away (`fourtex inspect ... | head`): it took what it wanted.
        # Say nothing on a pipe nobody reads, and point stdout at /dev/null so the interpreter's
        # last flush does not fail again (the Python docs' recipe, "Note on SIGPIPE").
        _silence_stdout()
        return EXIT_FAILED
    elif isinstance(e, KeyboardInterrupt):
        click.echo(f"{command}: interrupted by {'SIGTERM' if isinstance(e, Terminated) else 'SIGINT'}; "
                   f"nothing partial was written", err=True)
        return EXIT_INTERRUPTED
    elif isinstance(e, ValueError) and not isinstance(e, UnicodeError):  # InvalidArgument: a bad argument
        status, text = EXIT_USAGE, str(e)
    elif isinstance(e, FourtexError):
        status, text = EXIT_FAILED, str(e)
    elif isinstance(e, MemoryError):
        status, text = EXIT_FAILED, ("out of memory: the input needs more than this machine, its cgroup or "
                                     "`ulimit -v` allows")
    elif isinstance(e, OSError):
        where = show_path(e.filename) + ": " if e.filename else ""
        status, text = EXIT_FAILED, f"{where}{e.strerror or e}"
    elif type(e).__module__.startswith("fourtex."):  # fourtex's own error types (no OpenGL context, ...)
        status, text = EXIT_FAILED, str(e)
    else:
        status = EXIT_FAILED
        text = f"{command} failed: {type(e).__name__}: {e} (an internal error; {TRACEBACK_ENV}=1 prints where)"
        if os.environ.get(TRACEBACK_ENV) == "1":
            traceback.print_exception(e, file=sys.stderr)
    click.echo(f"error: {text}", err=True)
    return status


def _silence_stdout() -> None:
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # no real descriptor (a test runner's buffer)
        pass


def _raise_terminated(signum, frame):
    raise Terminated()


def _show_warning(message, category, filename, lineno, file=None, line=None):
    try:
        click.echo(f"warning: {message}", err=True)
    except (OSError, ValueError):
        pass


def check_environment() -> None:
    """Usage errors in the environment, found before any work: a bad ``$FOURTEX_MAX_PIXELS`` (exit 2)."""
    try:
        default_max_pixels()
    except ValueError as e:
        raise CommandError(str(e), EXIT_USAGE) from None


@contextmanager
def guarded(command: str | None = None):
    """Run a command in the one error style (see the module docstring).

    SIGTERM raises :class:`Terminated` in the block (main thread only), so it ends the
    command like Ctrl-C: writers remove their temporaries, the exit status is 130.
    Output streams escape what they cannot encode (file names that are not UTF-8)
    instead of raising.
    """
    name = command or _command_name()
    main = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGTERM, _raise_terminated) if main else None
    for stream in (sys.stdout, sys.stderr):
        if hasattr(stream, "reconfigure"):
            try:
                stream.reconfigure(errors="backslashreplace")
            except (ValueError, OSError):
                pass
    shown = warnings.showwarning
    warnings.showwarning = _show_warning
    try:
        check_environment()
        yield
    except (click.exceptions.ClickException, click.exceptions.Exit, click.exceptions.Abort, SystemExit):
        raise
    except BaseException as e:  # noqa: BLE001 - every way a command can end is reported in one style
        status = _report(e, name)
        sys.exit(status)
    finally:
        warnings.showwarning = shown
        if main:
            signal.signal(signal.SIGTERM, old)


def _command_name() -> str:
    ctx = click.get_current_context(silent=True)
    return ctx.info_name if ctx is not None and ctx.info_name else "fourtex"


def handle_errors(fn):
    """Run a command's callback inside :func:`guarded` (every command's callback is wrapped)."""
    if getattr(fn, "_fourtex_guarded", False):
        return fn

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with guarded():
            return fn(*args, **kwargs)

    wrapper._fourtex_guarded = True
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


#: Largest scene file read (a scene is a few KiB of TOML; its data lives in the files it names).
MAX_SCENE_BYTES = 16 << 20


def check_scene_file(path) -> None:
    """Usage error (exit 2) unless ``path`` is a regular file of at most 16 MiB: a FIFO or ``/dev/zero`` as the
    scene would block or stream for ever (checked on the open descriptor, before any byte is read)."""
    try:
        with open_regular(path) as f:
            size = os.fstat(f.fileno()).st_size
    except FourtexError as e:
        reason = "scene file not found" if e.reason == "no such file" else e.reason
        raise CommandError(f"{show_path(path)}: {reason}", EXIT_USAGE) from None
    if size > MAX_SCENE_BYTES:
        raise CommandError(f"{show_path(path)}: {size:,} bytes, more than a scene may have ({MAX_SCENE_BYTES:,})",
                           EXIT_USAGE)


def set_max_pixels(value: int | None) -> None:
    """Apply ``--max-pixels`` to this process and to the worker processes it starts."""
    if value is not None:
        os.environ[MAX_PIXELS_ENV] = str(value)


#: The ``--max-pixels`` option of commands that read images.
max_pixels_option = click.option(
    "--max-pixels", type=click.IntRange(1), default=None, metavar="N",
    help="Refuse images of more pixels, checked from the header before decoding "
         "[default: what this machine's memory holds, about memory / 256 B; or $FOURTEX_MAX_PIXELS].")


#: Image files fourtex writes, by extension, and what each stores (``fourtex.io.images.write_image`` decides).
IMAGE_OUTPUT_ENCODINGS = {".png": "8-bit sRGB", ".exr": "linear float", ".tif": "linear float",
                          ".tiff": "linear float"}
IMAGE_OUTPUT_EXTENSIONS = tuple(IMAGE_OUTPUT_ENCODINGS)


def image_output_help() -> str:
    """``".png (8-bit sRGB), .exr, .tif or .tiff (linear float)"``: the formats an ``-o IMAGE`` takes."""
    groups: dict[str, list[str]] = {}
    for ext, what in IMAGE_OUTPUT_ENCODINGS.items():
        groups.setdefault(what, []).append(ext)
    return ", ".join(f"{', '.join(exts[:-1])} or {exts[-1]} ({what})" if len(exts) > 1 else f"{exts[0]} ({what})"
                     for what, exts in groups.items())


def check_extension(path, allowed, option: str) -> None:
    """Usage error (exit 2) unless ``path`` ends in one of ``allowed``: checked before any work."""
    if Path(path).suffix.lower() not in allowed:
        raise click.BadParameter(f"{path}: unsupported extension {Path(path).suffix or '(none)'!r} "
                                 f"(use {', '.join(allowed)})", param_hint=option)


def check_report_path(path) -> None:
    """A ``--report`` path must be ``*.json`` or ``*.html``, a file (not a folder), and writable: checked first."""
    check_extension(path, (".json", ".html"), "'--report'")
    check_output_file(path, "'--report'")
