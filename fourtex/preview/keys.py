"""Scene key validators: the one place a scene value is checked, for every section and every stage's keys.

Each validator takes the raw TOML value and the key path (``camera.fov``,
``object[2].uv_scale``) and returns the parsed value or raises :class:`SceneError`
naming that key, so a bad scene exits with status 2 and says which key and why. They
are written for hostile files: booleans are not numbers, an integer too large for a
float (TOML integers have any number of digits) is out of range rather than an
``OverflowError``, magnitudes are bounded where the renderer's arithmetic needs it, and
paths that loop, are too long or are not regular files are refused.

A key parser for :func:`fourtex.preview.scene.register_key` is
``parse(value, key_path, ctx)``; :func:`choice_parser` builds one, and the others are
wrapped in a lambda (``lambda v, key, ctx: number(v, key, gt=0.0)``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fourtex.core.errors import FourtexError

__all__ = [
    "MAX_COORDINATE",
    "MAX_RADIANCE",
    "MAX_UV",
    "ParseContext",
    "SceneError",
    "boolean",
    "choice",
    "choice_parser",
    "color",
    "integer",
    "integer_or",
    "number",
    "pair",
    "show",
    "string",
    "table",
    "type_name",
    "vector",
]

#: Largest |coordinate|, length or angle in degrees a scene may give: 1e12 is far beyond
#: any preview scene (the Earth's radius is 6.4e9 mm), and keeps every product of up to
#: four lengths in the intersection and ray-differential formulas (~1e48) far inside
#: float64; ``radius = 1e300`` made ``r * r`` overflow.
MAX_COORDINATE = 1e12
#: Largest |uv_scale| or |uv_offset|: at |s| = 1e6 a float64 coordinate still resolves
#: 1e-6 texel of a 8192-texel texture (ulp(1e6) = 1.2e-10); beyond, texel positions are
#: lost to rounding and footprints overflow.
MAX_UV = 1e6
#: Largest colour value (linear radiance) of a background, tint or light: far above any
#: display range, and small enough that sums over millions of samples stay finite.
MAX_RADIANCE = 1e30


class SceneError(FourtexError):
    """A bad scene: ``key`` is the key path (``object[2].uv_scale``), ``file`` the TOML file."""

    def __init__(self, reason: str, key: str, file: str | os.PathLike[str] | None = None):
        self.key = key
        self.file = None if file is None else str(file)
        super().__init__(reason, f"{self.file}: {key}" if self.file else key)


# --------------------------------------------------------------------------- messages


def type_name(v: Any) -> str:
    """The TOML name of a value's type (``integer``, ``array``, ``table``, ...)."""
    return {bool: "boolean", int: "integer", float: "number", str: "string", list: "array",
            dict: "table"}.get(type(v), type(v).__name__)


def _digits(v: int) -> int:
    """Decimal digits of ``v``, without ``str(v)`` (Python refuses to print integers of over 4300 digits)."""
    v = abs(v)
    d = int((max(v.bit_length(), 1) - 1) * math.log10(2)) + 1  # from 2**(bits-1) <= v: exact or one short
    return d + 1 if v >= 10 ** d else d


def show(v: Any) -> str:
    """A short printable form of a value for a message (never raises)."""
    if isinstance(v, (list, dict)) and len(v) > 16:
        return f"{type_name(v)} of {len(v)} entries"
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) >= 10 ** 60:
        return f"an integer of {_digits(v)} digits"
    try:
        r = repr(v)
    except (RecursionError, ValueError):
        return f"a deeply nested {type_name(v)}"
    return r if len(r) <= 60 else r[:57] + "..."


def _got(v: Any) -> str:
    return f"{type_name(v)} {show(v)}" if not (isinstance(v, int) and abs(v) >= 10 ** 60) else show(v)


# --------------------------------------------------------------------------- scalars


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def number(value: Any, key: str, *, gt: float | None = None, ge: float | None = None, lt: float | None = None,
           le: float | None = None, max_abs: float | None = None) -> float:
    """A finite number (integer or float, not a boolean) within the given bounds.

    Parameters
    ----------
    value : Any
        The raw TOML value.
    key : str
        Key path for the error.
    gt, ge, lt, le : float, optional
        Bounds: ``> gt``, ``>= ge``, ``< lt``, ``<= le``.
    max_abs : float, optional
        ``|value| <= max_abs``.

    Raises
    ------
    SceneError
        Not a number, not finite (an integer too large for a float included), or out of
        bounds; names ``key``.
    """
    if not _is_num(value):
        raise SceneError(f"expected a number, got {_got(value)}", key)
    try:
        x = float(value)
    except OverflowError:
        raise SceneError(f"must be finite, got {show(value)}", key) from None
    if not math.isfinite(x):
        raise SceneError(f"must be finite, got {x}", key)
    if gt is not None and not x > gt:
        raise SceneError(f"must be > {gt:g}, got {x:g}", key)
    if ge is not None and not x >= ge:
        raise SceneError(f"must be >= {ge:g}, got {x:g}", key)
    if lt is not None and not x < lt:
        raise SceneError(f"must be < {lt:g}, got {x:g}", key)
    if le is not None and not x <= le:
        raise SceneError(f"must be <= {le:g}, got {x:g}", key)
    if max_abs is not None and not abs(x) <= max_abs:
        raise SceneError(f"must be within +-{max_abs:g}, got {x:g}", key)
    return x


def integer(value: Any, key: str, lo: int, hi: int) -> int:
    """An integer (not a boolean, not a float) in ``lo..hi``."""
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise SceneError(f"expected an integer in {lo}..{hi}, got {_got(value)}", key)
    return int(value)


def integer_or(value: Any, key: str, words: Sequence[str], lo: int, hi: int) -> int | str:
    """One of ``words`` (e.g. ``"auto"``) or an integer in ``lo..hi``."""
    if isinstance(value, str) and value in words:
        return value
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        alts = " or ".join(f'"{w}"' for w in words)
        raise SceneError(f"expected {alts} or an integer in {lo}..{hi}, got {_got(value)}", key)
    return int(value)


def boolean(value: Any, key: str) -> bool:
    """``true`` or ``false``."""
    if not isinstance(value, bool):
        raise SceneError(f"expected true or false, got {_got(value)}", key)
    return value


def string(value: Any, key: str) -> str:
    """A string."""
    if not isinstance(value, str):
        raise SceneError(f"expected a string, got {_got(value)}", key)
    return value


def table(value: Any, key: str) -> Mapping:
    """A TOML table."""
    if not isinstance(value, Mapping):
        raise SceneError(f"expected a table, got {_got(value)}", key)
    return value


def choice(value: Any, key: str, choices: Sequence[str]) -> str:
    """Exactly one of ``choices``."""
    if not isinstance(value, str) or value not in choices:
        raise SceneError(f"expected one of {', '.join(choices)}, got {_got(value)}", key)
    return value


def choice_parser(choices: Sequence[str]) -> Callable[[Any, str, Any], str]:
    """A key parser accepting exactly one of ``choices`` (for :func:`fourtex.preview.scene.register_key`)."""
    choices = tuple(choices)

    def parse(value, key, ctx):
        return choice(value, key, choices)

    return parse


# --------------------------------------------------------------------------- tuples


def vector(value: Any, key: str, n: int = 3, *, max_abs: float = MAX_COORDINATE) -> tuple[float, ...]:
    """``n`` finite numbers ``[x, y, z]``, each within ``+-max_abs``."""
    if not isinstance(value, list) or len(value) != n or not all(_is_num(x) for x in value):
        raise SceneError(f"expected {n} numbers [x, y, z], got {_got(value)}", key)
    return tuple(number(x, key, max_abs=max_abs) for x in value)


def pair(value: Any, key: str, *, nonzero: bool = False, max_abs: float = MAX_UV) -> tuple[float, float]:
    """A number (used twice) or ``[a, b]``, finite, within ``+-max_abs``, optionally non-zero."""
    if _is_num(value):
        value = [value, value]
    if not isinstance(value, list) or len(value) != 2 or not all(_is_num(x) for x in value):
        raise SceneError(f"expected a number or 2 numbers, got {_got(value)}", key)
    out = tuple(number(x, key, max_abs=max_abs) for x in value)
    if nonzero and 0.0 in out:
        raise SceneError(f"must be non-zero, got {list(out)}", key)
    return out


def color(value: Any, key: str, *, max_value: float = MAX_RADIANCE) -> tuple[float, ...]:
    """A linear colour: a number (grey) or ``[r, g, b]``, each in ``[0, max_value]``."""
    if _is_num(value):
        value = [value]
    if not isinstance(value, list) or len(value) not in (1, 3) or not all(_is_num(x) for x in value):
        raise SceneError(f"expected a number or [r, g, b], got {_got(value)}", key)
    return tuple(number(x, key, ge=0.0, le=max_value) for x in value)


# --------------------------------------------------------------------------- paths


@dataclass
class ParseContext:
    """What key parsers may use: the scene folder and a texture cache."""

    base_dir: Path
    textures: dict = field(default_factory=dict)

    def resolve(self, value: Any, key: str, *, folder_suffixes: Sequence[str] = ()) -> Path:
        """A path (relative to the scene folder) that must exist as a regular file.

        Folders are accepted when their suffix is in ``folder_suffixes`` (``.ftex``
        bundles). A symlink loop, a name the file system refuses (a component over 255
        bytes, a path over its limit) or anything else that cannot be looked up is a
        SceneError naming ``key``.
        """
        if not isinstance(value, str) or not value:
            raise SceneError(f"expected a file path (string), got {_got(value)}", key)
        if "\x00" in value:
            raise SceneError("the path contains a NUL character", key)
        p = Path(value)
        if not p.is_absolute():
            p = self.base_dir / p
        try:
            p = p.resolve()
            if p.is_dir() and p.suffix.lower() in folder_suffixes:
                return p
            exists, regular = p.exists(), p.is_file()
        except RuntimeError:  # Path.resolve before Python 3.13: "Symlink loop from ..."
            raise SceneError(f"symlink loop at {show(value)}", key) from None
        except OSError as e:  # ENAMETOOLONG, ELOOP, EACCES ...
            raise SceneError(f"cannot look up {show(value)}: {e.strerror or e}", key) from None
        except UnicodeEncodeError:
            raise SceneError(f"the path {show(value)} cannot be encoded for this file system", key) from None
        if not exists:
            raise SceneError(f"file not found: {p}", key)
        if not regular:
            raise SceneError(f"not a file: {p}", key)
        return p
