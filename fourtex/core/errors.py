"""The one error type fourtex raises for bad input, and how names appear in its messages."""

from __future__ import annotations

import os


def show_path(path) -> str:
    """``path`` as it should appear on one line of a message.

    A name that is printable text is shown as it is. One holding a newline, another
    control character or bytes that are not UTF-8 (Python keeps those as lone
    surrogates) is shown in double quotes with those characters escaped
    (``"a\\nb.png"``, ``"caf\\xe9.png"``), so an error stays on one line and names the
    file unambiguously (issue 23).
    """
    if isinstance(path, (bytes, bytearray)):
        path = bytes(path).decode("utf-8", "surrogateescape")
    text = os.fspath(path) if isinstance(path, os.PathLike) else str(path)
    if isinstance(text, bytes):
        text = text.decode("utf-8", "surrogateescape")
    if text.isprintable():
        return text
    # Undecodable bytes (lone surrogates) become \xNN; then every other unprintable character is escaped.
    try:
        raw = text.encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")
    except UnicodeEncodeError:  # a surrogate that stands for no byte (from JSON, say)
        raw = text.encode("utf-8", "backslashreplace").decode("utf-8")
    inner = "".join(c if c.isprintable() and c != '"' else '\\"' if c == '"' else
                    c.encode("unicode_escape").decode("ascii") for c in raw)
    return f'"{inner}"'


def show_bytes(n: int | float) -> str:
    """A byte count as it should appear in a message: ``"512 B"``, ``"1.5 KiB"``, ``"768.0 KiB"``, ``"2.3 GiB"``.

    The unit is the largest binary unit that keeps the number at 1 or more, so a small
    size never reads "0.0 GiB" (issue 22).
    """
    value, units = float(n), ("B", "KiB", "MiB", "GiB", "TiB", "PiB")
    k = 0
    while abs(value) >= 1024 and k < len(units) - 1:
        value /= 1024
        k += 1
    return f"{int(value):,} B" if k == 0 else f"{value:,.1f} {units[k]}"


class FourtexError(Exception):
    """Bad input or a failed stage: the message names the file or key and the reason.

    Parameters
    ----------
    message : str
        What went wrong.
    path : str, optional
        The file (or scene key path) concerned; prefixed to the message
        (through :func:`show_path`, so odd names stay on one line).
    """

    def __init__(self, message: str, path: str | None = None):
        self.path = None if path is None else (path if isinstance(path, str) else os.fsdecode(path))
        self.reason = message
        super().__init__(f"{show_path(self.path)}: {message}" if self.path else message)


class InvalidArgument(FourtexError, ValueError):
    """A bad argument to a public function (a parameter out of bounds, a malformed array).

    Both a :class:`FourtexError`, which the public API promises for bad input, and a
    :class:`ValueError`, which callers of the pure functions have always caught; the
    command line reports it as a usage error (exit status 2).
    """
