"""The filter registry: name -> filter function, all with one call signature.

Every filter is ``fn(texture, s, t, J, *, sigma=0.5, precision="float64", **options)
-> ndarray (N, C) float64`` with

* ``texture`` a :class:`fourtex.sampling.texture.Texture`,
* ``s, t`` (N,) normalised coordinates (any real value, wrapped periodically; texel
  ``x`` of a ``W``-wide level has its centre at ``s = (x + 0.5)/W``, ``t`` runs down
  the image),
* ``J`` (N, 2, 2) footprint Jacobians ``d(u, v)/d(X, Y)`` in level-0 texels per pixel,
* ``sigma`` the Gaussian pixel filter's standard deviation in pixels,
* ``precision`` "float64" or "float32" (kernel arithmetic; output is float64).

Rows with non-finite s, t or J return 0 (finite); which rows those are is
``fourtex.sampling.footprint.footprint(J, ...).valid``. Valid rows are never NaN.
A filter module registers itself with ``FILTERS.register(name, fn)`` and is listed in
:mod:`fourtex.sampling.filters` (docs/architecture.md, "Adding a filter").
"""

from __future__ import annotations

from fourtex.core.registry import Registry

__all__ = ["FILTERS", "get_filter", "sample", "filter_names"]

#: name -> filter function (signature in the module docstring).
FILTERS: Registry = Registry("filter")


def filter_names() -> list[str]:
    """Registered filter names, sorted."""
    return FILTERS.names()


def get_filter(name: str):
    """The filter function registered as ``name``; ValueError listing valid names."""
    return FILTERS.get(name)


def sample(name: str, texture, s, t, J, *, sigma: float = 0.5, precision: str = "float64",
           **options):
    """Run filter ``name``: ``get_filter(name)(texture, s, t, J, sigma=..., ...)``."""
    return get_filter(name)(texture, s, t, J, sigma=sigma, precision=precision, **options)
