"""Texture filters behind one registry: point, bilinear, trilinear, EWA, Fourier, the two ground truths and the GL filters.

The call signature is documented in :mod:`fourtex.sampling.filters.registry`. Each
module below registers its filters when imported; a new filter module joins by
being added to this list (docs/architecture.md, "Adding a filter").
"""

# truth (imported after reference, as listed) registers the ``reference`` entry point (both
# reconstructions, converged) over the single pass.
from fourtex.sampling.filters import bilinear, ewa, fourier, reference, trilinear, truth  # noqa: E402,F401
from fourtex.sampling.filters.reference import SampleCapWarning  # noqa: E402
from fourtex.sampling.filters.registry import FILTERS, filter_names, get_filter, sample

# The OpenGL filters (docs/gpu.md) belong to the optional extra fourtex[gpu]: imported on first use.
for _name, _attr in (("gl-fourier", "sample_gl_fourier"), ("gl-trilinear", "sample_gl_trilinear"),
                     ("gl-aniso", "sample_gl_aniso")):
    FILTERS.register_lazy(_name, f"fourtex.gpu.filters:{_attr}", hint="pip install 'fourtex[gpu]'")

__all__ = ["FILTERS", "get_filter", "sample", "filter_names", "SampleCapWarning"]
