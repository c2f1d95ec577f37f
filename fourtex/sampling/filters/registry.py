"""The filter registry: name -> :class:`~fourtex.sampling.filters.contract.Filter` record, and the one call.

Every filter is called as ``sample(name, texture, s, t, J, *, sigma=0.5,
precision="float64", options=None, **keywords) -> ndarray (N, C) float64`` (or by
calling its record the same way, without ``name``) with

* ``texture`` a :class:`fourtex.sampling.texture.Texture`,
* ``s, t`` (N,) normalised coordinates (any real value, wrapped periodically; texel
  ``x`` of a ``W``-wide level has its centre at ``s = (x + 0.5)/W``, ``t`` runs down
  the image),
* ``J`` (N, 2, 2) footprint Jacobians ``d(u, v)/d(X, Y)`` in level-0 texels per pixel,
* ``sigma`` the Gaussian pixel filter's standard deviation in pixels,
* ``precision`` "float64" or "float32" (kernel arithmetic; output is float64),
* ``options`` the filter's parsed options object (or a mapping), and ``keywords`` its
  options by name (parsed through the record's options class) and its hooks.

Rows with non-finite s, t or J return 0 (finite); which rows those are is
``fourtex.sampling.footprint.footprint(J, ...).valid``. Valid rows are never NaN.
A filter module registers its record with ``FILTERS.register(name, record)`` and is
listed in :mod:`fourtex.sampling.filters` (docs/architecture.md, "Adding a filter").
:func:`check_filter_name` is the one check of a filter name; callers turn its
``ValueError`` into their own error (a scene key, a command-line option).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from fourtex.core.registry import Registry
from fourtex.sampling.filters.contract import Filter, FilterOptions
from fourtex.sampling.texture import Texture

__all__ = ["FILTERS", "FilterRegistry", "get_filter", "sample", "filter_names", "check_filter_name",
           "filter_records"]


class FilterRegistry(Registry[Filter]):
    """A :class:`~fourtex.core.registry.Registry` of :class:`Filter` records.

    ``register(name, record)`` takes a record named ``name``; a bare callable with the
    filter signature is wrapped as an untyped record (:meth:`Filter.untyped`: its
    options pass through unchecked), for tests and experiments. A lazy entry
    (``register_lazy(name, "module:RECORD")``) must resolve to a record.
    """

    def register(self, name: str, item=None, *, replace: bool = False):
        if item is not None and not isinstance(item, Filter) and callable(item):
            item = Filter.untyped(name, item)
        if isinstance(item, Filter) and item.name != name:
            raise ValueError(f"filter record {item.name!r} registered as {name!r}")
        return super().register(name, item, replace=replace)

    def get(self, name: str) -> Filter:
        """The record registered as ``name`` (imported now if lazy).

        Raises
        ------
        ValueError
            :func:`check_filter_name`'s message for an unknown name; a lazy entry whose
            module cannot be imported, or that is not a record.
        """
        check_filter_name(name)
        item = super().get(name)
        if not isinstance(item, Filter):
            raise ValueError(f"filter {name!r} must be a Filter record, got {type(item).__name__}")
        return item


#: name -> :class:`Filter` record.
FILTERS: FilterRegistry = FilterRegistry("filter")


def check_filter_name(name) -> str:
    """``name`` if a filter is registered under it (loaded or not), else ValueError listing the names."""
    if not isinstance(name, str) or name not in FILTERS:
        raise ValueError(f"unknown filter {name!r} (one of: {', '.join(FILTERS.names())})")
    return name


def filter_names() -> list[str]:
    """Registered filter names, sorted."""
    return FILTERS.names()


def get_filter(name: str) -> Filter:
    """The record registered as ``name``, callable like :func:`sample` without the name.

    Raises
    ------
    ValueError
        Unknown name (the message lists the valid ones), or an extra that is not installed.
    """
    return FILTERS.get(name)


def filter_records() -> list[Filter]:
    """Every registered record (lazy ones imported now), sorted by name; an entry that cannot
    be imported is left out (its ``get`` raises the reason)."""
    out = []
    for name in FILTERS.names():
        try:
            out.append(FILTERS.get(name))
        except ValueError:
            continue
    return out


def sample(name: str, texture: Texture, s: ArrayLike, t: ArrayLike, J: ArrayLike, *, sigma: float = 0.5,
           precision: str = "float64", options: Mapping[str, Any] | FilterOptions | None = None,
           **keywords: Any) -> np.ndarray:
    """Run filter ``name``: ``get_filter(name)(texture, s, t, J, sigma=..., precision=..., ...)``.

    ``options`` (an options object or mapping) and keyword options are parsed once by
    the filter's options class; hooks (``stats``, ``ray_uv``, ``timings``) pass through.
    Returns (N, C) float64.

    Examples
    --------
    >>> import numpy as np
    >>> from fourtex.sampling.filters import sample
    >>> from fourtex.sampling.texture import Texture
    >>> texture = Texture(np.full((64, 64, 3), 0.5))
    >>> J = np.tile(np.eye(2) / 64, (2, 1, 1))  # one texel per pixel
    >>> sample("ewa", texture, np.array([0.25, 0.5]), np.array([0.5, 0.5]), J).round(6).tolist()
    [[0.5, 0.5, 0.5], [0.5, 0.5, 0.5]]
    """
    return get_filter(name)(texture, s, t, J, sigma=sigma, precision=precision, options=options, **keywords)
