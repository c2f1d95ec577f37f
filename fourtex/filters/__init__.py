"""Texture filters: one registry, one call signature (SPEC §7).

Every filter is ``fn(texture, s, t, J, *, sigma=0.5, precision="float64", **options)
-> ndarray (N, C) float64`` with

* ``texture`` a :class:`fourtex.texture.Texture`,
* ``s, t`` (N,) normalised coordinates (any real value, wrapped periodically; texel
  ``x`` of a ``W``-wide level has its centre at ``s = (x + 0.5)/W``, ``t`` runs down
  the image),
* ``J`` (N, 2, 2) footprint Jacobians ``d(u, v)/d(X, Y)`` in level-0 texels per pixel,
* ``sigma`` the Gaussian pixel filter's standard deviation in pixels,
* ``precision`` "float64" or "float32" (kernel arithmetic; output is float64).

Rows with non-finite s, t or J return 0 (finite); which rows those are is
``fourtex.footprint.footprint(J, ...).valid``. Valid rows are never NaN.

Registered: ``point``, ``bilinear``, ``trilinear``, ``ewa``, ``reference`` and
``fourier`` (the last imported on first use from :mod:`fourtex.filters.fourier`).
"""

from __future__ import annotations

import importlib

from fourtex.filters.bilinear import sample_bilinear
from fourtex.filters.ewa import sample_ewa
from fourtex.filters.reference import SampleCapWarning, sample_reference
from fourtex.filters.trilinear import sample_point, sample_trilinear

__all__ = ["FILTERS", "get_filter", "sample", "filter_names", "SampleCapWarning"]


class _Lazy:
    """A filter imported on first call, so a missing module breaks only its own use."""

    def __init__(self, module: str, attr: str):
        self.module, self.attr = module, attr
        self.__name__ = attr
        self.__doc__ = f"{module}.{attr} (imported on first use)"

    def resolve(self):
        try:
            return getattr(importlib.import_module(self.module), self.attr)
        except (ImportError, AttributeError) as exc:
            raise ValueError(f"filter {self.attr!r} is unavailable: {exc}") from exc

    def __call__(self, *args, **kwargs):
        return self.resolve()(*args, **kwargs)


#: name -> filter function; all share the signature in the module docstring.
FILTERS: dict = {
    "point": sample_point,
    "bilinear": sample_bilinear,
    "trilinear": sample_trilinear,
    "ewa": sample_ewa,
    "reference": sample_reference,
    "fourier": _Lazy("fourtex.filters.fourier", "sample_fourier"),
}


def filter_names() -> list[str]:
    """Registered filter names, sorted."""
    return sorted(FILTERS)


def get_filter(name: str):
    """The filter function registered as ``name``; ValueError listing valid names."""
    try:
        fn = FILTERS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown filter {name!r}; valid filters: "
                         f"{', '.join(filter_names())}") from None
    return fn.resolve() if isinstance(fn, _Lazy) else fn


def sample(name: str, texture, s, t, J, *, sigma: float = 0.5, precision: str = "float64",
           **options):
    """Run filter ``name``: ``get_filter(name)(texture, s, t, J, sigma=..., ...)``."""
    return get_filter(name)(texture, s, t, J, sigma=sigma, precision=precision, **options)
