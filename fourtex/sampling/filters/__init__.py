"""Texture filters behind one registry: point, bilinear, trilinear, EWA, Fourier, the ground truths and the GL filters.

Each filter is a :class:`~fourtex.sampling.filters.contract.Filter` record (its
implementation, frozen options and capabilities) registered in :data:`FILTERS` by the
module below that defines it; a new filter module joins by being added to this list
(docs/architecture.md, "Adding a filter"). The call is documented in
:mod:`fourtex.sampling.filters.registry`.
"""

from fourtex.sampling.filters import bilinear, ewa, fourier, trilinear, truth  # noqa: F401
from fourtex.sampling.filters.contract import Contract, Filter, FilterOptions, NoOptions, OptionError, Variant
from fourtex.sampling.filters.reference import SampleCapWarning
from fourtex.sampling.filters.registry import (
    FILTERS,
    check_filter_name,
    filter_names,
    filter_records,
    get_filter,
    sample,
)

# The OpenGL filters (docs/gpu.md) belong to the optional extra fourtex[gpu]: their records
# live in fourtex.gpu (a higher layer), imported on first use.
for _name, _attr in (("gl-fourier", "GL_FOURIER"), ("gl-trilinear", "GL_TRILINEAR"), ("gl-aniso", "GL_ANISO")):
    FILTERS.register_lazy(_name, f"fourtex.gpu.filters:{_attr}", hint="pip install 'fourtex[gpu]'")

__all__ = ["FILTERS", "get_filter", "sample", "filter_names", "filter_records", "check_filter_name",
           "SampleCapWarning", "Filter", "FilterOptions", "NoOptions", "OptionError", "Contract", "Variant"]
