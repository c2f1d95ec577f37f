"""The filter contract: the :class:`Filter` record every filter registers, and its frozen options.

A filter is one record in :data:`fourtex.sampling.filters.registry.FILTERS`:

* ``run(texture, s, t, J, options, *, sigma, precision, **hooks) -> (N, C)``, the
  implementation. It receives validated arguments (``s, t`` float64 (N,), ``J`` float64
  (N, 2, 2), ``sigma`` a positive float, ``precision`` "float64" or "float32") and its
  options already parsed. (A filter of an optional extra defines its record in its own
  module, and the registry lists that record lazily: ``FILTERS.register_lazy(name,
  "module:RECORD")``.)
* ``options``: a frozen :class:`FilterOptions` dataclass. Each field is one option with
  its bounds (:func:`option`); an options object is parsed **once** (from a scene table,
  the command line or keyword arguments), names the option it rejects
  (:class:`OptionError`), is hashable and keys the caches of what it selects;
* capability metadata: ``backend`` ("cpu" or "gl"), the ``precisions`` its kernels
  compute in, the CPU counterpart whose options a GL filter ``shares``, the per-call
  ``hooks`` it accepts besides options (``stats``, ``ray_uv``, ``timings``), and the
  :class:`Contract` it promises (plus :class:`Variant` option sets that promise another).
  ``tests/sampling/test_contract.py`` generates the contract and extremes tests from
  these: registering a filter is what gets it tested.

Calling the record (or :func:`fourtex.sampling.filters.registry.sample`) checks the
common arguments in one place, parses keyword options through the options class
unless an options object is given, and runs the filter. Rows with non-finite
``s, t`` or ``J`` return 0 (docs/design.md §7).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, TypeVar

import numpy as np

from fourtex.sampling.filters.common import check_coords, check_precision, check_sigma

__all__ = ["Filter", "FilterOptions", "NoOptions", "Contract", "Variant", "OptionError", "option",
           "BACKENDS", "WIDE_LIMITS", "CENTRE_VALUES"]

#: Where a filter runs.
BACKENDS = ("cpu", "gl")
#: What a footprint far wider than the texture gives: the exact texture mean, the box
#: pyramid's 1x1 level (which maketx's resampling makes differ from the mean on odd
#: sizes), the value at ``J = 0`` (the filter ignores the footprint), or no promise (None).
WIDE_LIMITS = ("mean", "top-level", "ignored", None)
#: What ``J = 0`` gives: the level-0 bilinear lookup, the nearest level-0 texel, or
#: neither (None: e.g. the band-limited interpolant's point value).
CENTRE_VALUES = ("bilinear", "nearest", None)

Opts = TypeVar("Opts", bound="FilterOptions")


class OptionError(ValueError):
    """An unknown filter option, or one outside its bounds.

    Attributes
    ----------
    option : str or None
        The option's name (None when several are unknown), so that a scene can name
        its key (``object[0].options.ewa.radius``).
    """

    def __init__(self, message: str, option: str | None = None):
        super().__init__(message)
        self.option = option


def _short(value) -> str:
    """``repr`` of a value for a message, shortened (a 400-digit integer is not echoed)."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 10**30:
        return f"an integer of about {int(abs(value).bit_length() * 0.30103) + 1} digits"
    r = repr(value)
    return r if len(r) <= 40 else r[:37] + "..."


@dataclass(frozen=True)
class Bound:
    """What one option accepts (see :func:`option`)."""

    kind: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    choices: tuple = ()
    none: bool = False

    def describe(self) -> str:
        """The accepted values in words, for messages and docs."""
        if self.kind == "bool":
            text = "true or false"
        elif self.kind == "choice":
            text = "one of " + ", ".join(repr(c) for c in self.choices)
        else:
            def show(x):
                return f"{int(x)}" if self.kind == "int" else f"{x:g}"

            lo = "" if self.low is None else show(self.low)
            hi = "" if self.high is None else show(self.high)
            what = "an integer" if self.kind == "int" else "a finite number"
            if self.low is not None and self.high is not None:
                rng = (f"{lo}..{hi}" if self.kind == "int"
                       else f"{'(' if self.low_open else '['}{lo}, {hi}]")
                text = f"{what} in {rng}"
            elif self.low is not None:
                text = f"{what} {'>' if self.low_open else '>='} {lo}"
            else:
                text = what
        return text + (" or None" if self.none else "")

    def check(self, name: str, value):
        """``value`` normalised (Python bool/int/float/str), else :class:`OptionError` naming ``name``."""
        if value is None and self.none:
            return None
        bad = OptionError(f"option {name!r} must be {self.describe()}, got {_short(value)}", name)
        if self.kind == "bool":
            if not isinstance(value, (bool, np.bool_)):
                raise bad
            return bool(value)
        if self.kind == "choice":
            if not isinstance(value, str) or value not in self.choices:
                raise bad
            return value
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise bad
        if self.kind == "int":
            if isinstance(value, (float, np.floating)) and (not math.isfinite(value) or int(value) != value):
                raise bad
            value = int(value)
        else:
            try:
                value = float(value)
            except OverflowError:
                raise bad from None
            if not math.isfinite(value):
                raise bad
        if self.low is not None and not (value > self.low if self.low_open else value >= self.low):
            raise bad
        if self.high is not None and not value <= self.high:
            raise bad
        return value


def option(default, kind: str, *, low: float | None = None, high: float | None = None, low_open: bool = False,
           choices=(), none: bool = False):
    """A field of a :class:`FilterOptions` dataclass: ``default`` and the bounds it is checked against.

    ``kind``: ``"int"``, ``"real"``, ``"bool"`` or ``"choice"`` (one of ``choices``);
    ``low``/``high`` inclusive bounds (``low_open``: exclusive low); ``none``: None is
    also accepted (it then means what the filter documents, e.g. "no clamp").
    """
    if kind not in ("int", "real", "bool", "choice"):
        raise ValueError(f"option kind must be int, real, bool or choice, got {kind!r}")
    return field(default=default, metadata={"bound": Bound(kind, low, high, low_open, tuple(choices), none)})


@dataclass(frozen=True)
class FilterOptions:
    """Base of every filter's options: a frozen dataclass, one field per option.

    Fields made with :func:`option` are checked and normalised on construction (so
    ``EwaOptions(radius=64)`` and ``EwaOptions(radius=64.0)`` are equal and hash
    alike); :meth:`validate` adds cross-field rules. Subclasses hold no arrays or
    callables: options are hashable and key caches.
    """

    def __post_init__(self) -> None:
        for f in fields(self):
            bound = f.metadata.get("bound")
            if bound is not None:
                object.__setattr__(self, f.name, bound.check(f.name, getattr(self, f.name)))
        self.validate()

    def validate(self) -> None:
        """Cross-field checks (raise :class:`OptionError`); the base has none."""

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The option names, in field order."""
        return tuple(f.name for f in fields(cls))

    @classmethod
    def parse(cls: type[Opts], values: Mapping | FilterOptions | None = None, /, **more) -> Opts:
        """Options from a mapping (a scene table, a compare row), an options object or None, plus keywords.

        An instance of this class with no keywords is returned as it is.

        Raises
        ------
        OptionError
            An unknown name (the message lists the valid ones), a value out of its
            bounds, or an options object of another filter.
        """
        if isinstance(values, cls) and not more:
            return values
        if isinstance(values, FilterOptions):
            if not isinstance(values, cls):
                raise OptionError(f"expected {cls.__name__}, got {type(values).__name__}")
            values = values.as_dict()
        elif values is not None and not isinstance(values, Mapping):
            raise OptionError(f"options must be a mapping or {cls.__name__}, got {type(values).__name__}")
        merged = {**(values or {}), **more}
        names = cls.names()
        unknown = sorted(str(k) for k in merged if k not in names)
        if unknown:
            valid = ", ".join(names) if names else "none"
            raise OptionError(f"unknown option{'s' if len(unknown) > 1 else ''} {', '.join(unknown)} "
                              f"(valid: {valid})", unknown[0] if len(unknown) == 1 else None)
        return cls(**merged)

    def as_dict(self) -> dict:
        """Every option and its value."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def given(self) -> dict:
        """The options that differ from their defaults (what a caller chose)."""
        out = {}
        for f in fields(self):
            default = f.default if f.default is not MISSING else None
            if getattr(self, f.name) != default:
                out[f.name] = getattr(self, f.name)
        return out

    def replace(self: Opts, **changes) -> Opts:
        """A copy with some options changed (parsed and checked like any)."""
        return type(self).parse(self, **changes)


@dataclass(frozen=True)
class NoOptions(FilterOptions):
    """Options of a filter that takes none."""


@dataclass(frozen=True)
class Contract:
    """What a filter promises; the generated tests (tests/sampling/test_contract.py) check exactly this.

    The promises hold for the options they are stated with (a record's defaults, or a
    :class:`Variant`'s) on a texture without a bundle (pre-processed in memory with the
    defaults where the filter needs it).

    Every filter also promises the common rules: a constant texture gives the
    constant, invalid rows give 0 and leave the others alone, coordinates wrap with
    period 1 (``2^63`` is ``0``), outputs are finite, channels are independent, and
    float32 kernels stay within ``float32_bound`` of float64 on unit-range textures.

    Attributes
    ----------
    convex : bool
        Every output is a weighted average of texels with non-negative weights, so each
        channel stays within the texture's range.
    wide : str or None
        One of :data:`WIDE_LIMITS`: what a footprint far wider than the texture gives.
    centre : str or None
        One of :data:`CENTRE_VALUES`: what ``J = 0`` gives.
    float32_bound : float
        Largest ``|float32 - float64|`` on unit-range textures (README, docs/design.md §7).
    channel_bound : float
        Largest change of one channel's value when the other channels change: 0 for
        filters whose channels are computed independently (up to float rounding); an
        error-bounded truth that picks its route from all channels may move a channel by
        twice its bound.
    """

    convex: bool = True
    wide: str | None = "mean"
    centre: str | None = "bilinear"
    float32_bound: float = 2e-5
    channel_bound: float = 0.0

    def __post_init__(self) -> None:
        if self.wide not in WIDE_LIMITS:
            raise ValueError(f"wide must be one of {WIDE_LIMITS}, got {self.wide!r}")
        if self.centre not in CENTRE_VALUES:
            raise ValueError(f"centre must be one of {CENTRE_VALUES}, got {self.centre!r}")


@dataclass(frozen=True)
class Variant:
    """Options under which a filter promises another :class:`Contract` (the tests run each).

    ``options`` is a tuple of ``(name, value)`` pairs, so that the record stays hashable.
    """

    label: str
    options: tuple[tuple[str, Any], ...]
    contract: Contract


@dataclass(frozen=True)
class Filter:
    """A registered texture filter: implementation, options and capabilities (module docstring).

    Attributes
    ----------
    name : str
        The registry name (``--filter NAME``, ``filter = "NAME"`` in scenes).
    run : callable
        ``run(texture, s, t, J, options, *, sigma, precision, **hooks) -> (N, C)``. With
        no options class, ``run`` is an untyped callable with the old signature ``fn(texture, s, t, J, *,
        sigma, precision, **options)`` that validates its own options (a test's spy, an
        experiment): keyword options are passed through as given.
    options : type of FilterOptions or None
        The frozen options dataclass (``NoOptions`` when there are none).
    summary : str
        One line: what the filter computes.
    backend : {"cpu", "gl"}
    precisions : tuple of str
        The arithmetic its kernels run in; a GL filter computes in float32 whatever
        ``precision`` says.
    shares : str or None
        A GL filter's CPU counterpart: scene tables of that filter apply to this one
        for the options both have (:meth:`option_table`).
    hooks : tuple of str
        Per-call keywords that are not options (``stats`` to fill, ``ray_uv`` to call,
        ``timings`` to add to): passed to ``run`` as they are.
    contract : Contract
        What the default options promise.
    variants : tuple of Variant
        Other option sets the generated tests run, with what they promise.
    """

    name: str
    run: Callable
    options: type[FilterOptions] | None = NoOptions
    summary: str = ""
    backend: str = "cpu"
    precisions: tuple[str, ...] = ("float64", "float32")
    shares: str | None = None
    hooks: tuple[str, ...] = ()
    contract: Contract = Contract()
    variants: tuple[Variant, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"filter names must be non-empty strings, got {self.name!r}")
        if self.backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {self.backend!r}")
        bad = [p for p in self.precisions if p not in ("float64", "float32")]
        if bad or not self.precisions:
            raise ValueError(f"precisions must name float64 and/or float32, got {self.precisions!r}")
        if self.options is not None and not (isinstance(self.options, type)
                                             and issubclass(self.options, FilterOptions)):
            raise ValueError(f"options must be a FilterOptions subclass, got {self.options!r}")
        if not callable(self.run):
            raise ValueError(f"run must be callable, got {self.run!r}")
        clash = set(self.hooks) & set(self.option_names())
        if clash:
            raise ValueError(f"hooks {sorted(clash)} are also options of {self.name!r}")

    @classmethod
    def untyped(cls, name: str, fn: Callable) -> Filter:
        """A record for a bare callable with the filter signature (options passed through unchecked)."""
        return cls(name, fn, options=None, summary=getattr(fn, "__doc__", "") or "")

    def option_names(self) -> tuple[str, ...]:
        """The options this filter takes (empty for an untyped filter)."""
        return () if self.options is None else self.options.names()

    def parse(self, values: Mapping | FilterOptions | None = None, /, **more) -> FilterOptions:
        """This filter's options from a mapping or options object plus keywords (:meth:`FilterOptions.parse`).

        Raises
        ------
        OptionError
            Naming the filter and the option ("unknown ewa option bogus", "ewa option
            'radius' must be ...").
        """
        if self.options is None:
            raise ValueError(f"filter {self.name!r} is untyped: its options are not parsed")
        try:
            return self.options.parse(values, **more)
        except OptionError as e:
            msg = str(e)
            msg = msg.replace("option", f"{self.name} option", 1) if "option" in msg else f"{self.name}: {msg}"
            raise OptionError(msg, e.option) from None

    def option_table(self, tables: Mapping[str, Mapping]) -> dict:
        """The keyword options this filter reads from per-filter tables (``{filter name: {key: value}}``).

        Its counterpart's table (:attr:`shares`) first, for the options both filters
        have, then its own table over it: a scene's ``[object.options.fourier]``
        applies to ``gl-fourier`` too, while fourier's ``band`` (no GL form) does not.
        """
        out = {}
        if self.shares is not None and self.options is not None:
            mine = set(self.option_names())
            out.update({k: v for k, v in (tables.get(self.shares) or {}).items() if k in mine})
        out.update(tables.get(self.name) or {})
        return out

    def device(self) -> str:
        """What the filter runs on: ``"cpu"``, or the GL renderer's name (its implementation's ``device()``)."""
        fn = getattr(self.run, "device", None)
        return str(fn()) if callable(fn) else self.backend

    def __call__(self, texture, s, t, J, *, sigma: float = 0.5, precision: str = "float64",
                 options: Mapping | FilterOptions | None = None, **keywords) -> np.ndarray:
        """Run the filter: ``(N, C)`` float64 (docs/design.md §7).

        Parameters
        ----------
        texture : fourtex.sampling.texture.Texture
        s, t : array_like (N,)
            Normalised coordinates, any real value (wrapped periodically).
        J : array_like (N, 2, 2)
            Footprint Jacobians ``d(u, v)/d(X, Y)``, level-0 texels per pixel.
        sigma : float
            Gaussian pixel filter, pixels (positive, finite).
        precision : {"float64", "float32"}
            Kernel arithmetic (see :attr:`precisions`).
        options : mapping or FilterOptions, optional
            Parsed options (used as they are) or a mapping to parse.
        **keywords
            Options (parsed through :attr:`options`, over ``options``) and :attr:`hooks`.

        Raises
        ------
        ValueError
            Bad common arguments; :class:`OptionError` for bad options.
        """
        check_precision(precision)
        sigma = check_sigma(sigma)
        s, t, J = check_coords(s, t, J)
        fn = self.run
        if self.options is None:
            extra = dict(options.as_dict() if isinstance(options, FilterOptions) else (options or {}))
            return fn(texture, s, t, J, sigma=sigma, precision=precision, **{**extra, **keywords})
        hooks = {k: keywords.pop(k) for k in self.hooks if k in keywords}
        opts = self.parse(options, **keywords)
        return fn(texture, s, t, J, opts, sigma=sigma, precision=precision, **hooks)
