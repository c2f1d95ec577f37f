"""Compare rows: what a suite measures, one row table per suite, and the hook a new row joins through.

A *row* is data: what to run and how to label it. The texture suite's rows are
:class:`RowSpec` (a filter name, its options, a precision); the bump suite's are
``BumpRow`` and the depth-of-field suite's ``DofRow`` (their modules). Each suite owns
one :class:`RowTable` in :data:`ROW_TABLES`; its rows are whatever the table's
*providers* return, in registration order, the suite's built-in provider first.

A new row joins from one module, with no edit elsewhere::

    from fourtex.analysis.rows import RowSpec, register_rows

    register_rows("lanczos", lambda ctx: [RowSpec("lanczos", "lanczos")])            # texture
    register_rows("sbm k=3", lambda ctx: [BumpRow("sbm k=3", "sbm", 3)], suite="bump")

``provider(ctx: RowContext) -> list of rows``; ``notes(rows, ctx) -> list of markdown
lines``, if given, adds lines to that suite's report (e.g. which device ran the rows,
or why there are none). The module is listed in :mod:`fourtex.analysis` so it is
imported (docs/architecture.md, "Adding compare rows or a suite").

``fourtex compare --rows`` picks rows by glob from a suite's whole table (:func:`choose_rows`).
"""

from __future__ import annotations

import fnmatch
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fourtex.core.registry import Registry

__all__ = ["RowSpec", "REFERENCE_ROW", "BANDLIMITED_ROW", "TRUTHS", "DEFAULT_STORED", "stored_frequencies",
           "RowContext", "RowTable", "ROW_TABLES", "register_rows", "unregister_rows", "row_table", "spec_of", "dedupe",
           "choose_rows", "select_rows", "jsonable"]


@dataclass(frozen=True)
class RowSpec:
    """One row of the comparison: what to run and how to name it.

    Attributes
    ----------
    label : str
        Shown in the tables, the contact sheet and the plot; unique within a run.
    filter : str or callable
        A name in :data:`fourtex.sampling.filters.FILTERS` or
        :data:`fourtex.analysis.measure.PEERS`, or a callable
        ``fn(texture, s, t, J, *, sigma, precision, **options)``.
    options : dict
        Keyword options for the filter (e.g. ``{"frequencies": 64}``).
    precision : {"float64", "float32"}
    sweeps : tuple of str
        The sweeps this row belongs to (``"n"``, ``"harshness"``, ``"K"``,
        ``"rank"``, ``"precision"``, ``"peer"``, ...), for the report's notes.
    """

    label: str
    filter: Any
    options: dict = field(default_factory=dict)
    precision: str = "float64"
    sweeps: tuple = ()

    @property
    def filter_name(self) -> str:
        return self.filter if isinstance(self.filter, str) else getattr(self.filter, "__name__", "custom")

    @property
    def key(self) -> tuple:
        """Identity for de-duplication: the same filter, options and precision."""
        return (self.filter_name, tuple(sorted((k, repr(v)) for k, v in self.options.items())),
                self.precision)

    def params(self) -> dict:
        """JSON-friendly parameters: the options plus the precision."""
        p = {k: jsonable(v) for k, v in sorted(self.options.items())}
        p["precision"] = self.precision
        return p

    def spec(self) -> RowSpec:
        """The row as a :class:`RowSpec` (itself; suites' own row types convert)."""
        return self


#: The primary ground truth: the bilinear reconstruction under the Gaussian (docs/ground-truths.md).
REFERENCE_ROW = RowSpec("reference", "reference", {}, "float64", ("reference",))
#: The second ground truth: the trigonometric interpolant under the same Gaussian.
BANDLIMITED_ROW = RowSpec("reference bandlimited", "reference", {"reconstruction": "bandlimited"}, "float64",
                          ("reference",))
#: Truth name -> its reference row, primary first. A suite with other truths (e.g. bump
#: shading) passes its own names to :func:`fourtex.analysis.measure.measure_rows`.
TRUTHS = {"bilinear": REFERENCE_ROW, "bandlimited": BANDLIMITED_ROW}


def jsonable(v):
    """``v`` with numpy scalars as Python numbers, tuples as lists and anything else unknown as its repr."""
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating,)):
        return float(v)
    if isinstance(v, (bool, int, float, str)) or v is None:
        return v
    return repr(v)


#: Frequencies stored per bin by the in-memory pre-processing when none is asked for.
DEFAULT_STORED = 256


def stored_frequencies(scene) -> int:
    """Frequencies stored per bin for the scene's textures (bundles limit it; else :data:`DEFAULT_STORED`)."""
    stored = DEFAULT_STORED
    for obj in scene.objects:
        b = getattr(obj.texture, "bundle", None) if obj.texture is not None else None
        if getattr(b, "spline", None) is not None:
            continue  # a spline bundle: the thesis scheme's rows pre-process in memory, uncapped
        if b is not None:
            try:
                stored = min(stored, int(b.sets.kx.shape[1]))
            except AttributeError:
                n = (getattr(b, "params", {}) or {}).get("frequencies")
                if isinstance(n, int):
                    stored = min(stored, n)
    return stored


@dataclass(frozen=True)
class RowContext:
    """What a row provider may depend on.

    Attributes
    ----------
    quick : bool
        A reduced set is asked for (``fourtex compare --quick`` without ``--rows``).
    stored : int
        Frequencies stored per bin by the scene's textures (texture suite; 256 when
        they are pre-processed in memory): Fourier rows above it cannot run.
    scene : Scene or None
        The scene being compared, when there is one.
    """

    quick: bool = False
    stored: int = DEFAULT_STORED
    scene: Any = None

    @classmethod
    def for_scene(cls, scene, quick: bool = False) -> RowContext:
        """The context of ``scene``: its textures' stored frequencies, and ``quick``."""
        return cls(quick=bool(quick), stored=stored_frequencies(scene), scene=scene)


def spec_of(row) -> RowSpec:
    """A row of any suite as its :class:`RowSpec` (label, filter name, options, sweeps)."""
    if isinstance(row, RowSpec):
        return row
    spec = getattr(row, "spec", None)
    if not callable(spec):
        raise ValueError(f"rows must be RowSpec instances (or a suite's row type), got {row!r}")
    return spec()


class RowTable:
    """One suite's rows: providers called in registration order, the suite's built-in one first.

    Parameters
    ----------
    suite : str
        The suite's name (for messages).
    row_type : type
        What the providers return (:class:`RowSpec` for the texture suite).
    """

    def __init__(self, suite: str, row_type: type):
        self.suite = suite
        self.row_type = row_type
        self._providers: dict[str, Callable] = {}
        self._notes: dict[str, Callable] = {}

    def register(self, name: str, provider: Callable, *, notes: Callable | None = None,
                 replace: bool = False) -> None:
        """Add a provider (see the module docstring). ValueError for a taken name or a non-callable."""
        if not callable(provider):
            raise ValueError(f"provider must be callable, got {provider!r}")
        if notes is not None and not callable(notes):
            raise ValueError(f"notes must be callable, got {notes!r}")
        if name in self._providers and not replace:
            raise ValueError(f"a {self.suite} row provider named {name!r} is already registered")
        self._providers[name] = provider
        self._notes.pop(name, None)
        if notes is not None:
            self._notes[name] = notes

    def unregister(self, name: str) -> None:
        """Remove a provider (no error if absent)."""
        self._providers.pop(name, None)
        self._notes.pop(name, None)

    def names(self) -> list[str]:
        """Provider names in registration order."""
        return list(self._providers)

    def rows(self, ctx: RowContext) -> list:
        """Every provider's rows for ``ctx``, de-duplicated (:func:`dedupe`)."""
        rows: list = []
        for provider in list(self._providers.values()):
            got = provider(ctx)
            for r in got:
                if not isinstance(r, self.row_type):
                    raise ValueError(f"{self.suite} rows must be {self.row_type.__name__} instances, got {r!r}")
            rows.extend(got)
        return dedupe(rows)

    def notes(self, rows, ctx: RowContext) -> list[str]:
        """Every provider's notes on these measured rows, in registration order."""
        out: list[str] = []
        for notes in list(self._notes.values()):
            out.extend(notes(rows, ctx))
        return out


#: Suite name -> its :class:`RowTable` (each suite module registers its own).
ROW_TABLES: Registry = Registry("compare row table")


def row_table(suite: str) -> RowTable:
    """The row table of ``suite`` (ValueError listing the suites when unknown)."""
    return ROW_TABLES.get(suite)


def register_rows(name: str, provider: Callable, *, suite: str = "texture", notes: Callable | None = None,
                  replace: bool = False) -> None:
    """Add rows to a suite: ``provider(ctx: RowContext) -> list of rows`` (see the module docstring)."""
    row_table(suite).register(name, provider, notes=notes, replace=replace)


def unregister_rows(name: str, *, suite: str = "texture") -> None:
    """Remove a row provider (no error if absent). A suite's built-in provider is named ``"builtin"``."""
    row_table(suite).unregister(name)


def dedupe(rows) -> list:
    """Rows in order, a repeat of an earlier row's filter, options and precision dropped.

    Raises
    ------
    ValueError
        Two different rows share a label, or a texture row has a bad precision.
    """
    seen, labels, out = set(), set(), []
    for r in rows:
        spec = spec_of(r)
        if spec.precision not in ("float64", "float32"):
            raise ValueError(f"row {spec.label!r}: precision must be 'float64' or 'float32', got {spec.precision!r}")
        if spec.key in seen:
            continue
        if spec.label in labels:
            raise ValueError(f"two different rows are labelled {spec.label!r}")
        seen.add(spec.key)
        labels.add(spec.label)
        out.append(r)
    return out


def choose_rows(table: RowTable, ctx: RowContext, patterns) -> list:
    """The rows of ``table`` (all of them, whatever ``ctx.quick``) that match ``patterns`` (:func:`select_rows`).

    Raises
    ------
    ValueError
        A pattern matches no row: the message names the patterns and lists the rows.
    """
    rows = table.rows(RowContext(quick=False, stored=ctx.stored, scene=ctx.scene))
    chosen, unknown = select_rows(rows, patterns)
    if unknown or not chosen:
        what = ", ".join(repr(p) for p in unknown) if unknown else "the patterns given"
        raise ValueError(f"--rows: {what} match(es) no row of the {table.suite} suite; its rows are: "
                         + ", ".join(spec_of(r).label for r in rows)
                         + " (patterns are globs over row labels and filter names, comma-separated)")
    return chosen


def select_rows(rows, patterns) -> tuple[list, list[str]]:
    """The rows matching any of ``patterns``, in table order, and the patterns that match none.

    A pattern is a shell glob (``*``, ``?``, ``[...]``), compared without regard to case
    with each row's label (``fourier n=64``) and its filter name (``fourier``,
    ``bump-sbm``, ``dof-layered``): ``ewa`` picks the ``ewa`` and ``ewa f32`` rows,
    ``'fourier n=*'`` the frequency sweep.
    """
    pats = [p.strip() for p in patterns if p.strip()]
    hit = set()
    out = []
    for r in rows:
        spec = spec_of(r)
        names = (spec.label.lower(), spec.filter_name.lower())
        matched = [p for p in pats if any(fnmatch.fnmatchcase(n, p.lower()) for n in names)]
        if matched:
            out.append(r)
            hit.update(matched)
    return out, [p for p in pats if p not in hit]
