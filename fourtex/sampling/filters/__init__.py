"""Texture filters behind one registry: point, bilinear, trilinear, EWA, Fourier and the brute-force reference.

The call signature is documented in :mod:`fourtex.sampling.filters.registry`. Each
module below registers its filters when imported; a new filter module joins by
being added to this list (docs/architecture.md, "Adding a filter").
"""

from fourtex.sampling.filters import bilinear, ewa, fourier, reference, trilinear  # noqa: E402,F401
from fourtex.sampling.filters.reference import SampleCapWarning  # noqa: E402
from fourtex.sampling.filters.registry import FILTERS, filter_names, get_filter, sample

__all__ = ["FILTERS", "get_filter", "sample", "filter_names", "SampleCapWarning"]
